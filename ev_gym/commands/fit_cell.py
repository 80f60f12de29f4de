"""``ev-gym fit-cell``: fit the A123 cell tables, validate them, estimate the i3 pack resistance and
build the default i3 table set. Defaults reproduce the shipped files from ../shared/data."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1] / "data"
# the shipped tables are rewritten in place only from a source checkout; an installed package is never written into
IN_CHECKOUT = (Path(__file__).resolve().parents[2] / "pyproject.toml").is_file()
SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
# ingredients of the i3 tables not measured in the TUM trips (documented assumptions)
I3_R1_OVER_R0_25C = 0.5
I3_TAU1_25C_S = 20.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--a123-dir",
        type=Path,
        default=SHARED / "a123_cell",
        help="A123 tests (ocv/ and dyn/ with A123_OCV_*_S1..4, A123_DYN_*_s1..3)",
    )
    parser.add_argument("--samsung-dir", type=Path, default=SHARED / "samsung_nmc94")
    parser.add_argument("--tum-dir", type=Path, default=SHARED / "tum_bmw_i3")
    parser.add_argument("--out", type=Path, default=None,
                        help="parent of a123_lfp/ and i3_60ah/ (their files are replaced); default: the package's "
                             "ev_gym/data/battery in a source checkout, required for an installed package")
    parser.add_argument("--docs", type=Path, default=None, help="write validation/pack tables + plot here")
    parser.add_argument(
        "--validate-only", action="store_true", help="fit A123 and print the held-out RMSE table; write nothing"
    )


def _md(df) -> str:
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in df.iterrows():
        lines.append("| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in row) + " |")
    return "\n".join(lines)


def _staged(outputs, write, target: Path) -> None:
    """Run `write(directory)` into a scratch directory and hand each file to `outputs` for `target`."""
    import shutil
    import tempfile

    with tempfile.TemporaryDirectory() as scratch:
        write(Path(scratch))
        for f in sorted(Path(scratch).iterdir()):
            shutil.copyfile(f, outputs.path_for(target / f.name))


def _out_dir(out: Path | None) -> Path:
    """The folder the tables go to: the one given, else the shipped tables' folder in a source checkout."""
    from ev_gym.errors import ConfigError

    if out is not None:
        return out
    if not IN_CHECKOUT:
        raise ConfigError(f"fit-cell: give --out; without it the tables would replace the installed package's "
                          f"{DATA / 'battery'}")
    return DATA / "battery"


def _check_inputs(args) -> None:
    from ev_gym.errors import DataError

    dirs = [("--a123-dir", args.a123_dir)]
    if not args.validate_only:
        dirs += [("--samsung-dir", args.samsung_dir), ("--tum-dir", args.tum_dir)]
    for option, path in dirs:
        if not Path(path).is_dir():
            raise DataError(f"{option}: not a directory", file=str(path))


def run(args: argparse.Namespace) -> int:
    from ev_gym.fitting.a123 import fit_cell
    from ev_gym.fitting.validation import validate
    from ev_gym.outputs import OutputSet, check_dir

    _check_inputs(args)                       # inputs and outputs checked before any fitting
    if not args.validate_only:
        args.out = _out_dir(args.out)
        check_dir("--out", args.out)
        check_dir("--docs", args.docs)
    fit = fit_cell(args.a123_dir)
    val = validate(fit.tables, fit.runs)
    print("Held-out validation (ev_gym.model.battery.simulate_current_profile, 1-RC):")
    print(val.round(1).to_string(index=False))
    if args.validate_only:
        return 0
    from ev_gym.fitting.i3_pack import TempFactors, a123_temperature_factors, build_i3_tables, cell_r_25c_from_pack
    from ev_gym.fitting.samsung import read_samsung_ocv, read_samsung_resistance
    from ev_gym.fitting.table_io import write_table_set
    from ev_gym.fitting.tum_resistance import pack_resistance_table

    trips = sorted(Path(args.tum_dir).glob("Trip*.csv*"))
    steps, pack = pack_resistance_table(trips)
    print("\nTUM i3 pack resistance (1 s current steps, 96s1p):")
    print(pack.round(4).to_string(index=False))
    t = fit.tables
    fac: TempFactors = a123_temperature_factors(
        t.rc_temp_c, t.r0_ohm, t.r1_ohm, np.array([r.tau1_s for r in fit.rc]), t.rc_soc
    )
    s_soc, s_t, s_ocv = read_samsung_ocv(Path(args.samsung_dir) / "NMC_Samsung_LabTest_cell_00_OCV.csv")
    r_soc, r_t, r_ohm = read_samsung_resistance(Path(args.samsung_dir) / "NMC_Samsung_LabTest_cell_00_Ri.csv")
    r0_25 = cell_r_25c_from_pack(pack)
    i25 = int(np.argmin(np.abs(r_t - 25.0)))
    meta = {
        "source": "OCV: Samsung 94 Ah NMC lab OCV (SimSES, BSD-3-Clause); R temperature factors: A123 "
        "cell tests (Plett ESC data); R magnitude: TUM BMW i3 trips (Steinstraeter et al., "
        "IEEE DataPort 2020, doi:10.21227/6jr9-5235)",
        "licence": "derived tables: Apache-2.0 (ev_gym); inputs BSD-3-Clause (SimSES), MIT repository "
        "(esctoolbox-python), open access (TUM, cite)",
        "method": f"OCV 5..35 degC, held at the 5/35 degC curve outside; R SoC shape from Samsung 1 C "
        f"resistance at 25 degC; R0(25 degC) = TUM 1 s pack step resistance / 96 = "
        f"{r0_25 * 1e3:.3f} mOhm; R1(25 degC) = {I3_R1_OVER_R0_25C} R0 and tau1(25 degC) = "
        f"{I3_TAU1_25C_S} s (assumed, not measured); temperature factors of R0, R1, C1 from "
        f"the A123 fits ({fac.source})",
        "notes": "R0 factor vs T: "
        + ", ".join(f"{a:g}: {b:.2f}" for a, b in zip(fac.temp_c, fac.r0_factor, strict=True)),
    }
    i3 = build_i3_tables(
        ocv_soc=s_soc,
        ocv_temp_c=s_t,
        ocv_v=s_ocv,
        r_shape_soc=r_soc,
        r_shape_25c_ohm=r_ohm[i25],
        factors=fac,
        r0_cell_25c_ohm=r0_25,
        r1_cell_25c_ohm=I3_R1_OVER_R0_25C * r0_25,
        tau1_25c_s=I3_TAU1_25C_S,
        meta=meta,
    )
    with OutputSet() as outputs:   # both table sets (and the docs) together, or none
        _staged(outputs, lambda d: write_table_set(fit.tables, d), args.out / "a123_lfp")
        _staged(outputs, lambda d: write_table_set(i3, d), args.out / "i3_60ah")
        if args.docs is not None:
            _write_docs(Path(args.docs), val, pack, steps, outputs)
    print(f"\nwrote {args.out / 'a123_lfp'} and {args.out / 'i3_60ah'}")
    return 0


def _write_docs(docs: Path, val, pack, steps, outputs) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    outputs.write_text(docs / "battery_validation.md", _md(val.round(1)) + "\n")
    outputs.write_text(docs / "pack_resistance.md", _md(pack.round(4)) + "\n")
    fig, ax = plt.subplots(figsize=(6, 4))
    ok = steps[(steps.r_pack_ohm > 0) & (steps.r_pack_ohm < 2)]
    ax.scatter(ok.battery_temp_c, ok.r_pack_ohm, s=3, alpha=0.2, label="1 s current steps (TUM trips)")
    ax.plot(pack["Battery temperature [degC]"], pack["R pack median [Ohm]"], "k-o", label="median per 5 K bin")
    ax.plot([25, 0, -20], [0.24, 0.47, 1.76], "rs", label="study mean (96s2p GT-Suite model)")
    ax.set_xlabel("battery temperature [degC]")
    ax.set_ylabel("pack resistance [Ohm]")
    ax.set_yscale("log")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(outputs.path_for(docs / "img" / "pack_resistance.png"), dpi=110)
    plt.close(fig)
