"""Roles on the bus, enforced by Zenoh itself: ``gcs secure init DIR`` writes them.

See ``docs/security.md`` for the threat model and what each protection stops.
"""

from gcs.secure._lab import CLIENT_ROLES as CLIENT_ROLES
from gcs.secure._lab import ROLES as ROLES
from gcs.secure._lab import init_lab as init_lab
from gcs.secure._lab import role_rules as role_rules
