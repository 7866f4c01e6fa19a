"""The verdict of a verified run: ``pass`` or ``fail``, and the reasons.

A finishing path is judged before its length means anything. A run fails when
its verification finds any of:

* a scallop over the tolerance, beyond the verifier's sampling slack
  (``scallop_limit_mm``, at most 10 % over ``h``), on the samples at least
  ``edge_margin_mm`` inside the region (the ``judged`` samples);
* an uncut sample among them (one no cutting pose reached);
* a gouge deeper than the chord tolerance (straight moves may cut that far
  below a curved surface by design, no further);
* a rapid move through the part;
* a kinematic error (joint interpolation, TCP off) the kinematics stage could
  not refine within ``[tolerance] kinematic`` (also without verification);
* a hole machined (holes are keep-out: no pose may finish their surface);
* in the joint-space verification of the program (:mod:`csfc_core.stages.joint_space`): a
  deviation of the joint-interpolated motion from the straight CL moves over the kinematic
  tolerance (1 % slack), and the same scallop, uncut, gouge, rapid and hole checks, with the
  same limits, on the executed motion: the surface the machine leaves is what must be within
  the tolerances.

A run that skipped verification is ``unverified``. ``csfc run`` still writes
every file on a fail, prints one ``error: out of tolerance: ...`` line and
exits with code 3.

Examples
--------
>>> v = {"judged": {"max_scallop_mm": 0.125, "uncut_samples": 0}, "scallop_limit_mm": 0.11,
...      "max_gouge_mm": 0.0, "rapids_through_part": 0}
>>> verdict = judge(v, scallop=0.1, gouge_limit=0.005)
>>> verdict["status"], verdict["reasons"]
('fail', ['max scallop 0.125 mm over the limit 0.11 mm (tolerance 0.1 mm + sampling slack)'])
"""

from __future__ import annotations

from typing import Any, Mapping

#: Sampling slack assumed for a verifier that does not report its own ``scallop_limit_mm``.
DEFAULT_SLACK = 0.1


def kinematic_reason(kinematics: Mapping[str, Any] | None) -> str | None:
    """Why the joint interpolation fails its tolerance (the kinematics stage could not refine it),
    or None: ``kinematic error 4.66 mm over the tolerance 0.1 mm at point 911 (u=0.246, v=0) ...``."""
    if not kinematics or not kinematics.get("segments_over_tolerance"):
        return None
    worst = kinematics.get("worst_segment", {})
    uv = worst.get("uv")
    where = f"point {worst.get('index')}"
    if uv is not None and all(x == x for x in uv):  # not NaN: a CC point on the surface
        where += f" (u={uv[0]:.4g}, v={uv[1]:.4g})"
    elif worst.get("tip_mm") is not None:
        where += " (tip at " + ", ".join(f"{x:.3f}" for x in worst["tip_mm"]) + " mm)"
    gouge = kinematics.get("gouge_tolerance_mm")
    if gouge is not None and float(worst.get("sink_mm", 0.0)) > float(gouge) and (
            float(worst.get("error_mm", 0.0)) <= float(kinematics["tolerance_mm"])):
        return (
            f"kinematic error: the joint-interpolated tool sinks {float(worst['sink_mm']):.4g} mm towards the surface, "
            f"over the gouge tolerance {float(gouge):g} mm, at {where}: {kinematics['segments_over_tolerance']} "
            f"segments left after {kinematics.get('levels', 0)} levels of refinement"
        )
    return (
        f"kinematic error {float(worst.get('error_mm', kinematics.get('max_error_mm', 0.0))):.4g} mm over the "
        f"tolerance {float(kinematics['tolerance_mm']):g} mm at {where}: {kinematics['segments_over_tolerance']} "
        f"segments left after {kinematics.get('levels', 0)} levels of refinement"
    )


def unverified(reason: str, kinematics: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The verdict of a run whose CL path was not machined virtually; a kinematic error over its
    tolerance fails it all the same."""
    failed = kinematic_reason(kinematics)
    if failed:
        return {"status": "fail", "reasons": [failed, reason]}
    return {"status": "unverified", "reasons": [reason]}


def judge(
    verification: Mapping[str, Any], *, scallop: float, gouge_limit: float, kinematics: Mapping[str, Any] | None = None,
    joint_space: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The verdict on one verification report (keys of the built-in ``nbuffer`` verifier;
    a third-party verifier that reports only the totals is judged on those), when given the
    kinematics stage's report (a kinematic error left over its tolerance fails the run) and the
    joint-space verification of a program (its scallop, gouge and deviation, :func:`joint_reasons`)."""
    out = _judge(verification, scallop=scallop, gouge_limit=gouge_limit, kinematics=kinematics)
    if joint_space and joint_space.get("status") == "done":
        inner = _judge_joint(joint_space, scallop=scallop, gouge_limit=gouge_limit)
        reasons = joint_reasons(joint_space) + [f"joint space: {r}" for r in inner["reasons"]]
        out["reasons"] += reasons
        out["status"] = "fail" if out["reasons"] else "pass"
        out["joint_space"] = {**inner["measured"], "max_deviation_mm": float(joint_space["max_deviation_mm"]),
                              "deviation_limit_mm": float(joint_space["deviation_limit_mm"])}
    return out


def judge_program(joint_space: Mapping[str, Any], *, scallop: float, gouge_limit: float) -> dict[str, Any]:
    """The verdict on a program alone (``csfc verify JOB PROGRAM``): its joint-space verification's
    scallop, gouge, uncut area and rapids, and its deviation from the straight CL moves."""
    out = _judge_joint(joint_space, scallop=scallop, gouge_limit=gouge_limit)
    out["reasons"] = joint_reasons(joint_space) + out["reasons"]
    out["status"] = "fail" if out["reasons"] else "pass"
    out["measured"]["max_deviation_mm"] = float(joint_space["max_deviation_mm"])
    out["limits"]["deviation_mm"] = float(joint_space["deviation_limit_mm"])
    return out


def _judge_joint(joint_space: Mapping[str, Any], *, scallop: float, gouge_limit: float) -> dict[str, Any]:
    """The executed motion judged by the same limits as the CL path: the surface the machine leaves
    is what must be within the tolerances. (The kinematics stage refines the moves until they
    leave the straight CL moves by less than the kinematic tolerance and sink towards the surface
    by a share of the gouge tolerance, :mod:`csfc_core.stages.kinematic_error`.)"""
    return _judge(joint_space["verification"], scallop=scallop, gouge_limit=gouge_limit)


def joint_reasons(joint_space: Mapping[str, Any]) -> list[str]:
    """``joint-space deviation 4.66 mm over the limit 0.101 mm at line 911 of job.ngc (...)``, or nothing."""
    worst, limit = float(joint_space["max_deviation_mm"]), float(joint_space["deviation_limit_mm"])
    if worst <= limit:
        return []
    return [
        f"joint-space deviation {worst:.4g} mm over the limit {limit:.4g} mm at line {joint_space['max_deviation_line']} "
        f"of {joint_space['program']} ({joint_space['moves_over_deviation']} moves over it: the joints interpolated "
        f"between blocks leave the straight CL move)"
    ]


def _judge(
    verification: Mapping[str, Any], *, scallop: float, gouge_limit: float, kinematics: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    judged = verification.get("judged", verification)
    limit = float(verification.get("scallop_limit_mm", (1.0 + DEFAULT_SLACK) * scallop))
    measured = {
        "max_scallop_mm": float(judged.get("max_scallop_mm", verification.get("max_scallop_mm", 0.0))),
        "uncut_samples": int(judged.get("uncut_samples", verification.get("uncut_samples", 0))),
        "max_gouge_mm": float(verification.get("max_gouge_mm", 0.0)),
        "rapids_through_part": int(verification.get("rapids_through_part", 0)),
        "holes_machined_samples": int(verification.get("holes", {}).get("machined_samples", 0)),
    }
    reasons = []
    kinematic = kinematic_reason(kinematics)
    if kinematic:
        reasons.append(kinematic)
    if measured["max_scallop_mm"] > limit:
        reasons.append(
            f"max scallop {measured['max_scallop_mm']:.4g} mm over the limit {limit:.4g} mm "
            f"(tolerance {scallop:g} mm + sampling slack)"
        )
    if measured["uncut_samples"]:
        share = float(judged.get("uncut_fraction", 0.0))
        reasons.append(f"{measured['uncut_samples']} samples uncut ({100 * share:.2f} % of the judged area)")
    if measured["max_gouge_mm"] > gouge_limit:
        reasons.append(f"gouge {measured['max_gouge_mm']:.4g} mm deeper than the chord tolerance {gouge_limit:g} mm")
    if measured["rapids_through_part"]:
        reasons.append(f"{measured['rapids_through_part']} rapid moves through the part")
    if measured["holes_machined_samples"]:
        reasons.append(f"a hole machined ({measured['holes_machined_samples']} samples inside holes finished)")
    return {
        "status": "fail" if reasons else "pass",
        "reasons": reasons,
        "limits": {
            "scallop_mm": limit,
            "gouge_mm": gouge_limit,
            "edge_margin_mm": verification.get("edge_margin_mm"),
        },
        "measured": measured,
    }


def summary(verdict: Mapping[str, Any]) -> str:
    """One line: ``pass``, ``unverified: why`` or ``fail: reason; reason``."""
    reasons = "; ".join(verdict.get("reasons", []))
    return verdict["status"] if verdict["status"] == "pass" or not reasons else f"{verdict['status']}: {reasons}"
