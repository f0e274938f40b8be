"""JSON Schemas of lhd's files: plan.json (`plan.schema.json`, JSON Schema 2020-12)."""
from __future__ import annotations

import json
from pathlib import Path

PLAN_SCHEMA_PATH = Path(__file__).resolve().parent / "plan.schema.json"


def plan_schema() -> dict:
    """The JSON Schema of plan.json (what Plan.to_dict writes)."""
    return json.loads(PLAN_SCHEMA_PATH.read_text())
