"""The block profilers of the HHT loop (benchmarks/bench_step_parts_hht.py) and of the
explicit loop (benchmarks/bench_step_parts.py) are generated from the production loops'
source by markers: a refactor of ``hht_loop.run_steps`` or ``explicit_loop.run_steps`` that
drops a marker must fail here, in CI, not the next time someone profiles."""
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _profiler(name="bench_step_parts_hht"):
    sys.path.insert(0, str(BENCH))
    try:
        import importlib
        mod = importlib.import_module(name)
    finally:
        sys.path.remove(str(BENCH))
    return mod


def test_every_marker_is_a_statement_of_the_loop_body():
    prof = _profiler()
    src = prof._timed_source()  # raises naming the markers it did not find
    # one counter read per block boundary, plus the last block's close
    assert src.count("_c = cycles(); tsc[") == prof.N_BLOCKS
    assert src.count("_c0 = cycles()") == 1
    compile(src, "<run_steps_timed>", "exec")  # still Python after the insertions


def test_every_explicit_marker_is_a_statement_of_the_loop_body():
    prof = _profiler("bench_step_parts")
    src = prof._timed_source()  # raises naming the markers it did not find, in order
    # one counter read per block boundary after the first, plus the close of the last
    assert src.count("_c = cycles(); tsc[step, ") == prof.N_BLOCKS
    assert src.count("_c0 = cycles(); _cs = _c0") == 1
    assert src.count(f"tsc[step, {prof.N_BLOCKS}] += _c - _cs") == 1
    compile(src, "<run_steps_timed>", "exec")  # still Python after the insertions


def test_the_explicit_profilers_second_pass_copy_is_generated():
    prof = _profiler("bench_step_parts")
    src = prof._again_source()  # raises if the pass or the statement after it is missing
    again = ("element_forces_slots(x, vh, slot_dirs, slot_el, slot_k, slot_c, slot_l0, "
             "slot_lim, w2, slot_f0, slot_f1, slot_dl, alive2, f2, bf2)")
    assert src.count(again) == 1
    assert src.count("alive2[:] = alive") == 1 and src.count("w2[:] = slot_w") == 1
    first = src.index("se, dp, fe, nb = element_forces_slots(")
    assert src.index("alive2[:] = alive") < first and src.index("w2[:] = slot_w") < first
    assert first < src.index(again)
    compile(src, "<run_steps_again>", "exec")
