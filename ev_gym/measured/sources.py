"""Source notes for calibrated parameters: the evidence behind a value, as text a config file can carry.

A note is a `loop_report.SourceNote` (key "section.field", value, text); `ev-gym loop --write-config` can put
it in the config's provenance so that the file says where each calibrated number comes from.
"""

from __future__ import annotations

from ev_gym.measured.loop_report import LoopReport, SourceNote


def regen_torque_note(report: LoopReport) -> SourceNote | None:
    """Evidence for `motor.regen_torque_max_nm` from a loop report (of `run_loop`): the
    regen_torque_limit effect's fitted cap (Nm, with its SE) and the loop's `regen_torque_check` against the
    measured motor-torque channel the fit never uses. None if the loop did not name the effect."""
    effect = report.effect("regen_torque_limit")
    check = report.regen_torque_check
    if effect is None:
        return None
    cap = float(effect.parameters["regen_torque_max_nm"])
    se = float(effect.uncertainty["regen_torque_max_nm"])
    trips = report.trips.fit
    text = (f"regenerative torque cap {cap:.1f} +- {se:.1f} Nm: named by the calibration loop (effect "
            f"regen_torque_limit) from battery current, voltage and SOC of the TUM i3 trips {', '.join(trips)} "
            "(Steinstraeter et al., IEEE DataPort 2020, doi:10.21227/6jr9-5235)")
    if check:
        text += (f"; the measured motor-torque channel, never fitted, floors at {check['measured_floor_nm']:.2f} Nm "
                 f"(0.1th percentile, {check['n_trips']} trips; {check['braking_share_beyond_cap']:.2%} of braking "
                 "samples beyond the cap). The stock 250 Nm regen envelope was an estimate.")
    return SourceNote(key="motor.regen_torque_max_nm", value=cap, stderr=se, text=text,
                      measured_floor_nm=check["measured_floor_nm"] if check else None)
