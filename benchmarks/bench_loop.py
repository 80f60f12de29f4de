"""Wall time of the whole calibration loop over 10 shipped trips (5 fit + 5 holdout)."""

import time

from ev_gym.measured.calibrated_model import load_model
from ev_gym.measured.load import load_trip
from ev_gym.measured.pipeline import run_loop

if __name__ == "__main__":
    names = ["TripA02", "TripA04", "TripA09", "TripA15", "TripA16", "TripA17", "TripA24", "TripA27", "TripA29",
             "TripA31"]
    t0 = time.perf_counter()
    trips = [load_trip(n) for n in names]
    rep = run_loop(trips[:5], trips[5:], base=load_model(), progress=lambda s: None).report
    print(f"loop over {len(names)} trips: {time.perf_counter() - t0:.1f} s (effects: "
          f"{[e.name for e in rep.effects]})")
