"""The gain panel: one slider (with its number box) per sliding-mode gain, in the paper's
symbols, live or staged, with presets and resets.

The controller is the authority: every change goes out as a ``gains`` command and the
panel shows its ack or its refusal. Sliders follow the controller's status, so every
browser shows the gains that are flying.
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

import viser

from gcs.core.settings import GAIN_LIMITS
from gcs.core.smc import ALL_GAIN_NAMES, GAIN_NAMES, LAW_GAIN_SYMBOLS, SlidingModeGains
from gcs.ui._bus import BusClient
from gcs.ui._page import EditTracker, add_committed, set_value
from gcs.ui._panel import Notify, VehiclePanel

__all__ = [
    "DEFAULT_LIMITS",
    "GAIN_SYMBOLS",
    "GAIN_UNITS",
    "GainPanel",
    "default_preset_dir",
    "format_preset",
    "parse_preset",
    "parse_typed_gains",
]

GAIN_SYMBOLS: dict[str, str] = {
    "lambda_x": "λx",
    "lambda_y": "λy",
    "lambda_z": "λz",
    "lambda_psi": "λψ",
    "sigma_x": "σx",
    "sigma_y": "σy",
    "sigma_z": "σz",
    "sigma_psi": "σψ",
    "epsilon": "ε",
}
"""Slider labels: the paper's symbols for the names on the bus."""
_SYMBOLS = {**GAIN_SYMBOLS, **LAW_GAIN_SYMBOLS}  # typed and preset: smc-i, stsmc, … too

DEFAULT_LIMITS: dict[str, tuple[float, float]] = {n: GAIN_LIMITS[n] for n in ALL_GAIN_NAMES}
"""The sliders' ranges until the controller's ``gain_limits`` arrive (the core's table)."""
GAIN_UNITS: dict[str, str] = {
    **{f"lambda_{a}": "1/s" for a in ("x", "y", "z", "psi")},
    **{f"sigma_{a}": "m/s²" for a in ("x", "y", "z")},
    "sigma_psi": "rad/s²",
    "epsilon": "m/s",
}
"""Units of each gain, shown beside its symbol (λ sets the surface's slope; σ the
switching gain's size, an acceleration; ε the boundary layer's width on s, a speed)."""
_PRESET_NAME = re.compile(r"[A-Za-z0-9_-]{1,40}")


def default_preset_dir() -> Path:
    return Path.home() / ".config" / "smc-gcs" / "gain-presets"


def format_preset(gains: dict[str, float]) -> str:
    lines = ["# Sliding-mode gains (paper names; λ in 1/s, σ and ε as in eqs 15-18)", "[gains]"]
    lines += [f"{name} = {float(gains[name])!r}" for name in ALL_GAIN_NAMES if name in gains]
    return "\n".join(lines) + "\n"


def _in_range(
    who: str, label: str, name: str, value: float, limits: dict[str, tuple[float, float]]
) -> float:
    """``value`` if finite and within ``name``'s limits, else one line saying the range."""
    lo, hi = limits.get(name, DEFAULT_LIMITS[name])
    if not (math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{who}: {label} must be in [{lo:g}, {hi:g}], got {value:g}")
    return value


def parse_preset(text: str, limits: dict[str, tuple[float, float]]) -> dict[str, float]:
    """Gains from a preset file's text.

    Raises:
        ValueError: One line naming the gain and its allowed range.
    """
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"preset: not valid TOML ({exc})") from None
    table = doc.get("gains")
    if not isinstance(table, dict) or not table:
        raise ValueError("preset: needs a [gains] table with at least one gain")
    out: dict[str, float] = {}
    for name, value in table.items():
        if name not in _SYMBOLS:
            raise ValueError(f"preset: unknown gain {name!r}; allowed: {', '.join(ALL_GAIN_NAMES)}")
        if isinstance(value, bool) or not isinstance(value, int | float):
            lo, hi = limits.get(name, DEFAULT_LIMITS[name])
            raise ValueError(f"preset: {name} must be a number in [{lo:g}, {hi:g}]")
        out[name] = _in_range("preset", name, name, float(value), limits)
    return out


_GAIN_BY_TYPED: dict[str, str] = {
    **{name: name for name in ALL_GAIN_NAMES},
    **{symbol: name for name, symbol in _SYMBOLS.items()},
    "eps": "epsilon",
}


def parse_typed_gains(text: str, limits: dict[str, tuple[float, float]]) -> dict[str, float]:
    """Gains typed by a person as ``λx=2.5, σz: 0.3`` (the paper's symbols or the bus
    names; ``=``, ``:`` or a space between name and value; commas optional).

    Unlike a slider's own number box, which pins a typed value to its range, a value out of
    range is refused here, with the range.

    Raises:
        ValueError: One line naming the gain and its allowed range.
    """
    tokens = re.sub(r"[=:,;]", " ", text).split()
    if not tokens:
        raise ValueError("typed gains: nothing typed; e.g. λx=2.5 σz=0.3")
    if len(tokens) % 2:
        raise ValueError(f"typed gains: {tokens[-1]!r} has no value; type NAME=VALUE pairs")
    out: dict[str, float] = {}
    for typed, raw in zip(tokens[0::2], tokens[1::2], strict=True):
        name = _GAIN_BY_TYPED.get(typed)
        if name is None:
            allowed = " ".join(GAIN_SYMBOLS.values())
            raise ValueError(f"typed gains: unknown gain {typed!r}; allowed: {allowed}")
        label = f"{_SYMBOLS[name]} ({name})"
        if name in out:
            raise ValueError(f"typed gains: {label} is typed twice")
        try:
            value = float(raw)
        except ValueError:
            lo, hi = limits.get(name, DEFAULT_LIMITS[name])
            raise ValueError(
                f"typed gains: {label} must be a number in [{lo:g}, {hi:g}], got {raw!r}"
            ) from None
        out[name] = _in_range("typed gains", label, name, value, limits)
    return out


class GainPanel(VehiclePanel):
    """The gains folder of the GUI, bound to whichever vehicle is selected.

    A slider, or the number box beside it, commits when it is released, on Enter or on
    blur (:func:`~gcs.ui._page.add_committed`): one drag or one typed value is one gains
    command and one revision in the flight log, never one per keystroke or step.

    Args:
        gui: Where to build (``server.gui``).
        bus: The UI's bus client.
        vehicle: Returns the selected vehicle id (or None).
        notify: Shows a one-line result to the client that acted (or to everyone).
        preset_dir: Folder of the named presets (``NAME.toml``).
    """

    result: viser.GuiMarkdownHandle

    def __init__(
        self,
        gui: viser.GuiApi,
        bus: BusClient,
        *,
        vehicle: Callable[[], str | None],
        notify: Notify,
        preset_dir: Path,
    ) -> None:
        super().__init__(gui, bus, vehicle=vehicle, notify=notify)
        self.preset_dir = preset_dir
        self.sliders: dict[str, viser.GuiSliderHandle[float]] = {}
        self.mirrors: list[dict[str, viser.GuiSliderHandle[float]]] = []
        """More sliders for some gains elsewhere on the page (the tuning view), each
        committing and following the controller exactly as the panel's own."""
        self._syncing = False
        self._staged: dict[str, float] = {}
        self._edits = EditTracker()
        self._page_open: dict[int, dict[str, float]] = {}
        self.on_staged: Callable[[dict[str, float]], None] | None = None
        """Called with every gain staged so far after each change to them (empty once
        they are discarded or applied): the predictor flies them ahead."""
        self.on_applied: Callable[[dict[str, float], dict[str, float]], None] | None = None
        """Called with the staged gains once the controller accepted them, and the gains
        that flew before."""

        self.mode = gui.add_dropdown(
            "Mode",
            ("live", "apply"),
            initial_value="live",
            hint="live: sent when you release the slider or press Enter; "
            "apply: staged, then sent together",
        )
        for name in GAIN_NAMES:
            self.sliders[name] = add_committed(
                gui, self._slider_maker(gui, name), self._commit(name)
            )
        self.typed = gui.add_text(
            "Type gains",
            initial_value="",
            hint="exact values, refused out of range: e.g. λx=2.5 σz=0.3 (or lambda_x=2.5)",
        )
        send_typed = gui.add_button("Send typed")
        send_typed.on_click(lambda e: self._send_typed(e.client))
        self.apply_button = gui.add_button("Apply staged", disabled=True)
        self.apply_button.on_click(lambda e: self._apply_staged(e.client))
        self.discard_button = gui.add_button("Discard staged", disabled=True)
        self.discard_button.on_click(lambda e: self._discard())
        reset = gui.add_button_group("Reset to", ("Table I", "page open"))
        reset.on_click(self._reset)
        self.result = gui.add_markdown("")
        with gui.add_folder("Presets", expand_by_default=False):
            self.preset_name = gui.add_text("Name", initial_value="my-gains")
            save = gui.add_button("Save current as preset")
            save.on_click(lambda e: self._save_preset(e.client))
            self.preset_list = gui.add_dropdown("Preset", self._preset_names() or ("(none)",))
            load = gui.add_button("Load preset")
            load.on_click(lambda e: self._load_preset(e.client))

    def _slider_maker(
        self, gui: viser.GuiApi, name: str
    ) -> Callable[[], viser.GuiSliderHandle[float]]:
        def make() -> viser.GuiSliderHandle[float]:
            lo, hi = DEFAULT_LIMITS[name]
            step = 1e-4 if name == "epsilon" else 0.01
            slider = gui.add_slider(
                f"{GAIN_SYMBOLS[name]} ({GAIN_UNITS[name]})",
                min=lo,
                max=hi,
                step=step,
                initial_value=float(getattr(SlidingModeGains(), name)),
                hint=f"{name} in {GAIN_UNITS[name]}, allowed [{lo:g}, {hi:g}]; "
                "sent on release, Enter or leaving the box",
            )

            def edited(event: viser.GuiEvent[viser.GuiSliderHandle[float]]) -> None:
                if event.client is not None and not self._syncing:
                    self._edits.edited(name)

            slider.on_update(edited)
            return slider

        return make

    def add_mirror(
        self, gui: viser.GuiApi, names: tuple[str, ...], *, visible: bool = True
    ) -> dict[str, viser.GuiSliderHandle[float]]:
        """Sliders for ``names`` built where ``gui`` builds now, bound like the panel's own:
        the same commit (range check, live or staged) and the same sync from the status.

        Args:
            gui: Where to build.
            names: Gains on the bus (``lambda_x`` …).
            visible: Shown at first.
        """
        mirror: dict[str, viser.GuiSliderHandle[float]] = {}
        for name in names:
            slider = add_committed(gui, self._slider_maker(gui, name), self._commit(name))
            slider.visible = visible
            slider.min, slider.max = self.sliders[name].min, self.sliders[name].max
            set_value(slider, float(self.sliders[name].value))
            mirror[name] = slider
        self.mirrors.append(mirror)
        return mirror

    def _all_sliders(self) -> list[tuple[str, viser.GuiSliderHandle[float]]]:
        out = list(self.sliders.items())
        for mirror in self.mirrors:
            out += list(mirror.items())
        return out

    # ---- limits and sync from the controller ----------------------------------------
    def set_limits(self, limits: dict[str, Any]) -> None:
        """Slider ranges from the controller's ``gain_limits``."""
        for name, slider in self._all_sliders():
            lo_hi = limits.get(name)
            if isinstance(lo_hi, list | tuple) and len(lo_hi) == 2:
                slider.min, slider.max = float(lo_hi[0]), float(lo_hi[1])

    def limits(self) -> dict[str, tuple[float, float]]:
        return {n: (float(s.min), float(s.max)) for n, s in self.sliders.items()}

    def sync(self, gains: dict[str, float]) -> None:
        """Moves the sliders to the flying gains (not those staged or being edited)."""
        self._syncing = True
        try:
            for name, slider in self._all_sliders():
                value = gains.get(name)
                if value is None or name in self._staged or self._edits.editing(name):
                    continue
                if abs(float(slider.value) - value) > 1e-12:
                    set_value(slider, value)
        finally:
            self._syncing = False

    def remember_page_open(self, client_id: int, gains: dict[str, float]) -> None:
        self._page_open.setdefault(client_id, {k: gains[k] for k in GAIN_NAMES if k in gains})

    # ---- edits -------------------------------------------------------------------------
    def _commit(
        self, name: str
    ) -> Callable[[viser.GuiSliderHandle[float], viser.ClientHandle], None]:
        def on_commit(slider: viser.GuiSliderHandle[float], client: viser.ClientHandle) -> None:
            value = float(slider.value)
            self._edits.committed(name)
            vehicle = self.vehicle()
            try:  # a typed value past the slider's end (the page keeps it from clamping)
                _in_range("gains", f"{GAIN_SYMBOLS[name]} ({name})", name, value, self.limits())
            except ValueError as exc:
                if vehicle is None:
                    self.show(client, str(exc), False)
                else:
                    self._refused(vehicle, client, str(exc))
                return
            if self.mode.value == "apply":
                self._staged[name] = value
                self.apply_button.disabled = self.discard_button.disabled = False
                self.result.content = f"staged: {self._describe(self._staged)}"
                self._staged_changed()
                return
            flying = self._status_gains(vehicle) if vehicle else None
            if flying is not None and flying.get(name) == value:
                return  # a second commit of the same value (Enter, then blur)
            self.send({name: value}, client)

        return on_commit

    def send(self, changes: dict[str, float], client: viser.ClientHandle | None) -> bool:
        """Sends one gains command; shows the ack or the refusal, and the sliders go back to
        what is flying when it is refused."""
        vehicle = self.vehicle()
        if vehicle is None:
            return self.show(client, "gains: no vehicle selected", False)
        reply = self.bus.command(vehicle, "gains", {"gains": changes})
        if not reply.ok:
            return self._refused(vehicle, client, f"gains refused: {reply.error}")
        ramp = reply.data.get("ramp_s", 0.0)
        rev = reply.data.get("gains_rev")
        return self.show(
            client, f"applied {self._describe(changes)} (rev {rev}, ramp {ramp:g} s)", True
        )

    def _refused(self, vehicle: str, client: viser.ClientHandle | None, text: str) -> bool:
        status = self._status_gains(vehicle)
        if status:
            self.sync(status)  # back to what is flying
        return self.show(client, text, False)

    def _status_gains(self, vehicle: str) -> dict[str, float] | None:
        feed = self.bus.vehicles.get(vehicle)
        return dict(feed.status.gains) if feed and feed.status else None

    @property
    def staged(self) -> dict[str, float]:
        """The gains staged now (a copy)."""
        return dict(self._staged)

    def _staged_changed(self) -> None:
        if self.on_staged is not None:
            self.on_staged(dict(self._staged))

    def _apply_staged(self, client: viser.ClientHandle | None) -> None:
        staged, self._staged = self._staged, {}
        self.apply_button.disabled = self.discard_button.disabled = True
        self._staged_changed()
        vehicle = self.vehicle()
        before = (self._status_gains(vehicle) if vehicle else None) or {}
        if staged and self.send(staged, client) and self.on_applied is not None:
            self.on_applied(staged, before)

    def _discard(self) -> None:
        self._staged = {}
        self._staged_changed()
        self.apply_button.disabled = self.discard_button.disabled = True
        vehicle = self.vehicle()
        gains = self._status_gains(vehicle) if vehicle else None
        if gains:
            self.sync(gains)
        self.result.content = "staged changes discarded"

    def _reset(self, event: viser.GuiEvent[viser.GuiButtonGroupHandle]) -> None:
        which = event.target.value
        if which == "Table I":
            table = SlidingModeGains()
            target = {name: float(getattr(table, name)) for name in GAIN_NAMES}
        else:
            cid = event.client.client_id if event.client is not None else -1
            target = self._page_open.get(cid, {})
            if not target:
                self.show(event.client, "reset: no gains recorded at page open", False)
                return
        self._stage_or_send(target, event.client)

    def _send_typed(self, client: viser.ClientHandle | None) -> None:
        try:
            gains = parse_typed_gains(str(self.typed.value), self.limits())
        except ValueError as exc:
            self.show(client, str(exc), False)
            return
        self._stage_or_send(gains, client)

    def stage(self, gains: dict[str, float], client: viser.ClientHandle | None) -> None:
        """Stages ``gains`` (switching to apply mode): another panel's choice (the gain
        landscape's cell) waits for Apply like the operator's own."""
        set_value(self.mode, "apply")
        self._stage_or_send(gains, client)

    def _stage_or_send(self, gains: dict[str, float], client: viser.ClientHandle | None) -> None:
        if self.mode.value == "apply":
            self._syncing = True
            try:
                for name, value in gains.items():
                    set_value(self.sliders[name], value)
            finally:
                self._syncing = False
            self._staged.update(gains)
            self.apply_button.disabled = self.discard_button.disabled = False
            self.result.content = f"staged: {self._describe(self._staged)}"
            self._staged_changed()
        else:
            self.send(gains, client)

    # ---- presets -----------------------------------------------------------------------
    def _preset_names(self) -> tuple[str, ...]:
        try:
            return tuple(sorted(p.stem for p in self.preset_dir.glob("*.toml")))
        except OSError:
            return ()

    def _save_preset(self, client: viser.ClientHandle | None) -> None:
        name = str(self.preset_name.value).strip()
        if not _PRESET_NAME.fullmatch(name):
            self.show(client, "preset name: 1-40 characters from A-Z a-z 0-9 _ -", False)
            return
        gains = {n: float(s.value) for n, s in self.sliders.items()}
        try:
            self.preset_dir.mkdir(parents=True, exist_ok=True)
            (self.preset_dir / f"{name}.toml").write_text(format_preset(gains))
        except OSError as exc:
            self.show(client, f"preset: cannot write {self.preset_dir}: {exc.strerror}", False)
            return
        self.preset_list.options = self._preset_names()
        set_value(self.preset_list, name)
        self.show(client, f"preset {name!r} saved", True)

    def _load_preset(self, client: viser.ClientHandle | None) -> None:
        name = str(self.preset_list.value)
        path = self.preset_dir / f"{name}.toml"
        try:
            gains = parse_preset(path.read_text(), self.limits())
        except OSError:
            self.show(client, f"preset {name!r}: not found in {self.preset_dir}", False)
            return
        except ValueError as exc:
            self.show(client, f"{name}.toml: {exc}", False)
            return
        self._stage_or_send(gains, client)

    # ---- output ------------------------------------------------------------------------
    @staticmethod
    def _describe(changes: dict[str, float]) -> str:
        return ", ".join(f"{GAIN_SYMBOLS.get(k, k)} = {v:.4g}" for k, v in changes.items())
