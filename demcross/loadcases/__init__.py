"""Load cases: what moves, what is fixed and which spheres are gripped, one module per case.

`loading.case` names the case; each module (platens.py, confined.py, tension.py) holds that case's
boundary conditions (`boundary(scenario, specimen)`), its own refusals (`check`), how its macro
response is measured (`axial`, `lateral`, used by demcross/response.py) and the reference engine's
implementation of its parts (the reference solver calls them). An engine runs a case only when its
adapter declares it in `load_cases` (default: platens only); `check` refuses the others, naming the
engine and the part it lacks. Shapes (demcross/shapes.py) are carved into the specimen before any
engine sees it, so every engine runs every shape.

Adding a case: a module here with NAME, PARTS, boundary, check, axial and lateral, one line in CASES,
and each adapter's part (then its name in the adapter's load_cases, and how it does each of the case's
PARTS in the adapter's load_case_fidelity: {part: (level, how)}, which fidelity_rows adds to the run's
fidelity table).
"""

from __future__ import annotations

import importlib
from types import ModuleType

from demcross.errors import InputError

# case -> module; the order is the order docs and messages list them in
CASES = {
    "platens": "demcross.loadcases.platens",
    "confined": "demcross.loadcases.confined",
    "tension": "demcross.loadcases.tension",
}
def case_module(case: str) -> ModuleType:
    if case not in CASES:
        raise InputError(f"loading.case = {case!r}: unknown load case; known: {', '.join(CASES)}")
    return importlib.import_module(CASES[case])


def supported_cases(adapter) -> tuple[str, ...]:
    return tuple(adapter.load_cases)


def check(adapter, scenario, specimen) -> None:
    """Refuse (InputError, exit 2) a case the engine cannot run, and what the case itself refuses."""
    case = scenario.loading.case
    module = case_module(case)
    if case not in supported_cases(adapter):
        raise InputError(
            f"loading.case = {case!r}: the {adapter.name} engine cannot run it yet: its part for the "
            f"{' and the '.join(p.replace('_', ' ') for p in module.PARTS)} is not written (it runs: {', '.join(supported_cases(adapter))}; "
            f"the reference engine runs every case)"
        )
    for other, module_name in CASES.items():
        if other != case:
            importlib.import_module(module_name).refuse_fields_of_other_cases(scenario)
    module.check(scenario, specimen)


def boundary(scenario, specimen):
    """The case's Boundary for this specimen (demcross.loadcases.base.Boundary)."""
    return case_module(scenario.loading.case).boundary(scenario, specimen)


def case_fidelity(adapter) -> list[dict]:
    """Every load case as this adapter runs it (`demcross engines`): one row per part of each case (a case
    without parts of its own, platens, one row with part None), level and how as load_case_fidelity
    declares them; a case the adapter does not run is unsupported, saying what `check` would refuse."""
    rows = []
    for case, module_name in CASES.items():
        module = importlib.import_module(module_name)
        runs = case in supported_cases(adapter)
        if not module.PARTS:
            rows.append({"case": case, "part": None, "level": "exact" if runs else "unsupported",
                         "how": "no part of its own: the law's wall_law and platen_motion rows" if runs
                         else f"the {adapter.name} engine does not run it"})
        for part in module.PARTS:
            level, how = (adapter.load_case_fidelity.get(part, ("unsupported", f"the {adapter.name} adapter has no "
                                                                f"{part.replace('_', ' ')}")) if runs else
                          ("unsupported", f"the {adapter.name} engine cannot run it yet: its part for the "
                                          f"{part.replace('_', ' ')} is not written"))
            rows.append({"case": case, "part": part, "level": level, "how": how})
    return rows


def fidelity_rows(adapter, scenario) -> list[dict]:
    """Rows of the run's fidelity table for the case's own parts (side walls, grips), as the adapter
    declares them in load_case_fidelity; a part it does not declare is unsupported (check refuses it)."""
    declared = adapter.load_case_fidelity
    rows = []
    for part, law in case_module(scenario.loading.case).PARTS.items():
        level, how = declared.get(part, ("unsupported", f"the {adapter.name} adapter has no {part.replace('_', ' ')}"))
        rows.append({"part": part, "law": law, "level": level, "how": how})
    return rows
