"""Whole rollouts of every planner setting used for a committed result, against recorded ones.

tests/data/planner_golden.json was recorded (tests/data/make_planner_golden.py --legacy) from the
flat planner flags of the planner before its plug-ins, on a small trained maze checkpoint; here the
same settings, written as planner plug-ins, must execute the very same actions on the same episodes.
Actions are compared exactly: they are discrete, and a sampled action only changes where two
floating-point scores tie to within rounding (the file was recorded on one CPU).
"""

import json
import sys
from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"
GOLDEN = json.loads((DATA / "planner_golden.json").read_text())
sys.path.insert(0, str(DATA))
import make_planner_golden  # noqa: E402
from test_planner import one_thread  # noqa: E402, F401  (the planner tests' one-thread fixture)



def test_the_recorded_cases_are_the_script_s():
    assert GOLDEN["episodes"] == [list(e) for e in make_planner_golden.EPISODES]
    assert GOLDEN["max_steps"] == make_planner_golden.MAX_STEPS
    for name, (envs, stochastic, flags, planner) in make_planner_golden.CASES.items():
        case = GOLDEN["cases"][name]
        assert (sorted(case["actions"]), case["stochastic"], case["flags"], case["planner"]) == (
            sorted(envs), stochastic, flags, json.loads(json.dumps(planner)))


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(GOLDEN["cases"]))
def test_planner_plugins_execute_the_recorded_actions(name):
    case = GOLDEN["cases"][name]
    for env, actions in case["actions"].items():
        got = make_planner_golden.rollouts(case["planner"], env, case["stochastic"], legacy=False)
        assert got == actions, f"{name} on {env}: the rollouts differ from the recorded ones"
