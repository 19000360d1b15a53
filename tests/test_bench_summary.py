"""The targets table of ``make bench`` (benchmarks/summary.py): read from the benchmarks' own outputs."""

import json
from types import SimpleNamespace

import pytest

import benchmarks.structured as structured_bench
from benchmarks.structured import NotReproducible, median_or_none, start_bounds
from benchmarks.summary import summarize
from indihinf.synth.structured.tune import StartSummary


def test_rows_whose_benchmark_has_not_run_say_so(tmp_path):
    rows = summarize(tmp_path)
    assert len(rows) == 10
    assert all(r.met is None and "not measured" in r.measured for r in rows)


def _structured(ac12_ratio: float, nn11_time: float) -> dict:
    plants = {"AC12": {"ratio": ac12_ratio, "time_s": 5.0, "hifoo_time_s": 13.1, "time_ratio": 5.0 / 13.1},
              "NN11": {"ratio": 0.89, "time_s": nn11_time, "hifoo_time_s": 0.2, "time_ratio": nn11_time / 0.2}}
    return {"attitude_reduced": {"wall_s_median": 0.9, "workers": 2, "wall_s_one_core_median": 1.7,
                                 "gamma": 0.946105},
            "compleib_static": {"plants": plants, "geomean_ratio": 0.95, "hifoo_total_time_s": 13.3,
                                "total_time_s": 5.0 + nn11_time}}


def test_a_row_is_met_exactly_when_its_measurement_meets_the_target(tmp_path):
    # AC12 at 1.011 x HIFOO misses "no plant above 1.01"; at 1.009 it meets it. NN11 (16 states, so a large
    # plant) at 0.19 s against HIFOO's 0.2 s meets "no slower"; at 0.21 s it misses.
    for ratio, nn11_time, met in ((1.011, 0.21, False), (1.009, 0.19, True)):
        (tmp_path / "structured.json").write_text(json.dumps(_structured(ratio, nn11_time)))
        rows = {r.work: r for r in summarize(tmp_path)}
        assert rows["attitude structured design `reduced`, 10 starts"].met is True   # 0.9 s < 1 s
        assert rows["structured static output feedback, COMPleib"].met is met
        assert rows["structured static output feedback, COMPleib, large plants"].met is met
        assert ("AC12 1.0110" in rows["structured static output feedback, COMPleib"].measured) is not met


def test_the_large_plant_row_shows_hifoos_number_of_starts_beside_and_is_judged_on_the_ten(tmp_path):
    # NN11 with 10 starts at 0.21 s misses "no slower than HIFOO's 0.2 s" even where the run with HIFOO's 3 random
    # starts (and the zero controller) took 0.15 s: the row is judged on the design as benchmarked for its gamma,
    # the other is context
    report = _structured(1.0, 0.21)
    report["compleib_static"]["plants"]["NN11"]["hifoo_start_count"] = {"starts": 4, "time_s": 0.15,
                                                                        "gamma": 0.0922, "ratio": 0.8858}
    (tmp_path / "structured.json").write_text(json.dumps(report))
    row = {r.work: r for r in summarize(tmp_path)}["structured static output feedback, COMPleib, large plants"]
    assert row.met is False
    assert "with HIFOO's 3 random starts and the zero controller (NN11 0.15 s (gamma 0.8858 x))" in row.measured
    assert "3 random starts" in row.peer


def _start(history, times, total):
    return StartSummary(index=0, kind="random", stable=bool(history), soft=history[-1] if history else float("inf"),
                        hard=-1.0, iterations=len(history), stabilize_iterations=0, evaluations=len(history),
                        status="stationary", time_s=total, history=tuple(history), history_time_s=tuple(times))


def test_start_bounds_give_the_quickest_start_within_1pct_and_the_share_of_time_after_settling():
    # The design's gamma is 100. A (2 s) first holds 100.9, within 1 % of it, 0.8 s into its run and settles at
    # 100.00005 (within 1e-6 of its end, 100) at 1.2 s. B (1 s) first holds 100.5 0.3 s into its run (later than A
    # on the run's clock, sooner on its own) and settles at 0.6 s. C (0.5 s) never stabilized: no trace, its time
    # counts in the total. So the quickest start within 1 % takes 0.3 s, and (2 - 1.2) + (1 - 0.6) = 1.2 s of the
    # 3.5 s are spent settled.
    a = _start([300.0, 100.9, 100.00005, 100.0], [0.0, 0.8, 1.2, 1.9], 2.0)
    b = _start([250.0, 100.5, 100.2, 100.2], [0.0, 0.3, 0.6, 0.9], 1.0)
    c = _start([], [], 0.5)
    bounds = start_bounds([a, b, c], 100.0)
    assert bounds["own_within_1pct_s"] == pytest.approx(0.3, abs=1e-12)
    assert bounds["settled_share"] == pytest.approx(1.2 / 3.5, abs=1e-12)
    # no start within 1 % of a lower gamma
    assert start_bounds([a, b, c], 90.0)["own_within_1pct_s"] is None


def test_a_median_ranks_a_value_never_reached_above_every_number():
    assert median_or_none([0.3, None, 0.1]) == 0.3
    assert median_or_none([None, 0.1, None]) is None
    assert median_or_none([0.2, 0.4]) == pytest.approx(0.3, abs=1e-15)
    assert median_or_none([0.1, None]) is None


def test_repeated_designs_are_timed_only_if_they_agree(monkeypatch):
    gammas = iter([1.5, 1.5, 1.5, 1.5, 1.6])
    monkeypatch.setattr(structured_bench, "_static_design", lambda plant, starts: SimpleNamespace(gamma=next(gammas)))
    result, times = structured_bench._timed_designs(None, 10, 3)
    assert result.gamma == 1.5 and len(times) == 3
    assert next(gammas) == 1.5   # three runs drawn, no more
    gammas = iter([1.5, 1.6])
    with pytest.raises(NotReproducible, match=r"\[1.5, 1.6\]"):
        structured_bench._timed_designs(None, 10, 2)


def test_a_slower_large_plant_says_what_bounds_its_time(tmp_path):
    report = _structured(1.0, 7.9)
    report["compleib_static"]["plants"]["NN11"].update(
        hifoo_gamma=0.104, one_core={"to_within_1pct_s": 0.05, "one_core_s": 11.3, "gamma": 0.0922,
                                     "value_at_reference_time": 0.0957, "own_within_1pct_s": 0.334,
                                     "settled_share": 0.123}, time_s_runs=[7.8, 7.9, 8.1])
    (tmp_path / "structured.json").write_text(json.dumps(report))
    row = {r.work: r for r in summarize(tmp_path)}["structured static output feedback, COMPleib, large plants"]
    assert row.met is False
    assert (", medians of 3 runs; slower: NN11 (16 states) 7.9 s against 0.2 s (the quickest start needs 0.33 s of "
            "one core to come within 1 % of the design's gamma; 12 % of the starts' time is spent settled, "
            "certifying)") in row.measured


def test_a_large_plant_whose_design_failed_is_not_counted_as_no_slower(tmp_path):
    # NN11 in time (0.19 s against HIFOO's 0.2 s) would meet the row; DLR1 (10 states) gave two gammas in its runs
    report = _structured(1.0, 0.19)
    report["compleib_static"]["plants"]["DLR1"] = {"gamma": None, "error": "the same design gave different gammas",
                                                   "time_s": 2.0, "hifoo_time_s": 1.9, "time_ratio": 2.0 / 1.9}
    (tmp_path / "structured.json").write_text(json.dumps(report))
    row = {r.work: r for r in summarize(tmp_path)}["structured static output feedback, COMPleib, large plants"]
    assert row.met is False
    assert "failed: DLR1 (the same design gave different gammas)" in row.measured


def test_a_failed_one_core_run_makes_the_time_to_hifoo_row_not_met(tmp_path):
    report = _structured(1.0, 11.0)
    report["compleib_static"]["plants"]["NN11"].update(hifoo_gamma=0.104, one_core={"error": "singular matrix"})
    (tmp_path / "structured.json").write_text(json.dumps(report))
    row = {r.work: r for r in summarize(tmp_path)}[
        "structured static output feedback, COMPleib, large plants, time to HIFOO's gamma"]
    assert row.met is False
    assert "NN11: the one-core run failed (singular matrix)" in row.measured


def test_time_to_hifoo_row_compares_the_one_core_trace_with_hifoos_time(tmp_path):
    # NN11 (16 states): within 1 % of HIFOO's gamma after 0.15 s on one core meets "no later than HIFOO's
    # 0.2 s"; after 0.25 s, or never, it misses
    work = "structured static output feedback, COMPleib, large plants, time to HIFOO's gamma"
    for reached, met in ((0.15, True), (0.25, False), (None, False)):
        report = _structured(1.0, 11.0)
        report["compleib_static"]["plants"]["NN11"].update(
            hifoo_gamma=0.104, one_core={"to_within_1pct_s": reached, "one_core_s": 88.0, "gamma": 0.0923,
                                         "value_at_reference_time": 0.0969,
                                         "to_within_1pct_s_runs": [0.12, reached, None]})
        (tmp_path / "structured.json").write_text(json.dumps(report))
        row = {r.work: r for r in summarize(tmp_path)}[work]
        assert row.met is met
        assert ("NN11 never (median" in row.measured) is (reached is None)
        assert f"(median of 0.12 s, {'never' if reached is None else f'{reached:.2f} s'}, never)" in row.measured
        assert "0.8875 x" in row.measured   # our final gamma over HIFOO's
        assert "held at HIFOO's time: 0.9317 x" in row.measured   # what stopping at HIFOO's 0.2 s would return


def test_the_suite_rows_read_benchmarks_tests_output(tmp_path):
    # a fast tier of 59 s that passed meets "< 60 s"; a full suite of 400 s misses "< 360 s"
    tier = {"cpu_s": 50.0, "counts": {"passed": 307}, "exit_code": 0, "load_average_start": [0.5, 0.5, 0.5]}
    report = {"tiers": {"fast": {**tier, "wall_s": 59.0, "within_target": True},
                        "full": {**tier, "wall_s": 400.0, "within_target": False}}}
    (tmp_path / "tests.json").write_text(json.dumps(report))
    fast, full = summarize(tmp_path)[-2:]
    assert (fast.met, full.met) == (True, False)
    assert "307 passed" in fast.measured and "400 s wall" in full.measured


def test_the_attitude_row_is_judged_on_the_design_as_the_config_ships_it(tmp_path):
    # 1.2 s as shipped misses "< 1 s" whatever another setting takes: the unscreened run is shown, not counted
    report = _structured(1.0, 11.0)
    report["attitude_reduced"].update(wall_s_median=1.2, screening={"screen_iter": 10, "abandoned_starts": [1, 2]},
                                      unscreened={"wall_s_median": 0.8, "gamma": 0.946105, "same_answer": True})
    (tmp_path / "structured.json").write_text(json.dumps(report))
    row = {r.work: r for r in summarize(tmp_path)}["attitude structured design `reduced`, 10 starts"]
    assert row.met is False
    assert "screened after 10 iterations as the config ships (2 abandoned); unscreened 0.80 s, the same answer" \
        in row.measured


def test_the_machine_note_reads_the_identification_peer_against_its_reference_time():
    from benchmarks.identify import PEER_IDLE_S
    from benchmarks.summary import _machine_note

    assert _machine_note(None) == ""
    note = _machine_note({"generator_60s_500Hz_delay_6ms": {"generic_17_variables": {"median_s": 2 * PEER_IDLE_S}}})
    assert "2.82 s on this machine" in note and "(2.00x its time)" in note
