"""Checks of the vehicle's design requirements (``[requirements]`` of the vehicle file, docs/requirements.md).

Each check is a dict ``{"requirement", "what", "value", "limit", "unit", "sense", "passed"}`` (``sense``: ">=" for a
minimum, "<=" for a maximum); a group of checks is
``{"passed": all passed, "checks": [...]}``, the ``requirements`` entry of the ``margins`` and ``flutter`` JSON
and of ``report.json``. An absent margin (``None``: the loop has no crossing there, so nothing limits it) passes.
"""

from __future__ import annotations

from rocketflex.eom.layout import label_kind
from rocketflex.vehicle.schema import Requirements


def _check(requirement: str, what: str, value, limit: float, unit: str, at_least: bool = True) -> dict:
    if value is None:
        passed = True
    else:
        passed = bool(value >= limit) if at_least else bool(value <= limit)
    return {"requirement": requirement, "what": what, "value": None if value is None else float(value),
            "limit": float(limit), "unit": unit, "sense": ">=" if at_least else "<=", "passed": passed}


def _group(checks: list[dict]) -> dict:
    return {"passed": all(c["passed"] for c in checks), "checks": checks}


def check_margins(margins: dict, req: Requirements) -> dict:
    """The margin requirements against one margins result.

    Parameters
    ----------
    margins : dict
        ``LoopMargins.to_dict()`` (the ``margins --json`` layout): ``rigid`` and ``modes``.
    req : Requirements
        The vehicle's requirements.

    Returns
    -------
    dict
        ``passed`` (bool) and ``checks``: rigid gain and phase margin, aerodynamic gain margin, and per elastic or
        slosh mode its gain margin (gain-stabilised) or phase margin (phase-stabilised).
    """
    r = margins["rigid"]
    checks = [_check("rigid_gain_margin_db", "rigid gain margin", r["gain_margin_db"], req.rigid_gain_margin_db,
                     "dB"),
              _check("rigid_phase_margin_deg", "rigid phase margin", r["phase_margin_deg"],
                     req.rigid_phase_margin_deg, "deg"),
              _check("aero_gain_margin_db", "aerodynamic gain margin", r["aero_gain_margin_db"],
                     req.aero_gain_margin_db, "dB")]
    for m in margins["modes"]:
        if m["stabilisation"] == "phase":
            checks.append(_check("flex_phase_margin_deg", f"{m['label']} phase margin (phase-stabilised)",
                                 m["phase_margin_deg"], req.flex_phase_margin_deg, "deg"))
        else:
            checks.append(_check("flex_gain_attenuation_db", f"{m['label']} gain margin (gain-stabilised)",
                                 m["gain_margin_db"], req.flex_gain_attenuation_db, "dB"))
    return _group(checks)


def check_flutter(boundaries: list[dict], max_q_pa: float, req: Requirements) -> dict:
    """The flutter requirement: no elastic flutter or divergence below ``flutter_q_factor`` times max q.

    Parameters
    ----------
    boundaries : list of dict
        The ``flutter --json`` boundaries (``label``, ``dynamic_pressure_pa``, ``unstable_from_start``).
    max_q_pa : float
        The nominal maximum dynamic pressure [Pa].
    req : Requirements
        The vehicle's requirements.

    Returns
    -------
    dict
        ``passed`` and ``checks``: one per elastic boundary (its dynamic pressure against the factor times max q;
        an elastic root unstable from the start of the sweep fails with value 0), or one passing check without a
        value when no elastic boundary was found in the swept range.
    """
    limit = req.flutter_q_factor * max_q_pa
    checks = []
    for b in boundaries:
        if label_kind(b["label"]) != "elastic":
            continue
        q = 0.0 if b.get("unstable_from_start") else b["dynamic_pressure_pa"]
        checks.append(_check("flutter_q_factor", f"{b['label']} {b.get('kind', 'boundary')}", q, limit, "Pa"))
    if not checks:
        checks.append(_check("flutter_q_factor", "no elastic boundary in the swept range", None, limit, "Pa"))
    return _group(checks)


def check_flight(values: dict, req: Requirements) -> dict:
    """The flight limits (slosh displacement, bending moment) that the vehicle sets.

    Parameters
    ----------
    values : dict
        ``max_slosh_displacement_m`` [m] and ``max_bending_moment_nm`` [N m] of a flight.
    req : Requirements
        The vehicle's requirements (a limit of None is not checked).

    Returns
    -------
    dict
        ``passed`` and ``checks`` (one per limit set).
    """
    checks = []
    if req.max_slosh_displacement_m is not None:
        checks.append(_check("max_slosh_displacement_m", "largest slosh displacement",
                             values["max_slosh_displacement_m"], req.max_slosh_displacement_m, "m", at_least=False))
    if req.max_bending_moment_nm is not None:
        checks.append(_check("max_bending_moment_nm", "largest bending moment", values["max_bending_moment_nm"],
                             req.max_bending_moment_nm, "N m", at_least=False))
    return _group(checks)
