"""Lessons for students: guided set-ups, each with one metric to watch and a claim that
the simulator checks (docs/lessons.md is the teacher's guide)."""

from gcs.lessons._catalogue import LESSONS as LESSONS
from gcs.lessons._catalogue import Lesson as Lesson
from gcs.lessons._catalogue import Variant as Variant
from gcs.lessons._catalogue import VehicleSpec as VehicleSpec
from gcs.lessons._catalogue import get_lesson as get_lesson
from gcs.lessons._checks import Finding as Finding
from gcs.lessons._checks import check_lesson as check_lesson
