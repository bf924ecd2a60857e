"""The block profiler of the HHT loop (benchmarks/bench_step_parts_hht.py) is generated from
the production loop's source by markers: a refactor of ``hht_loop.run_steps`` that drops a
marker must fail here, in CI, not the next time someone profiles."""
import sys
from pathlib import Path

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


def _profiler():
    sys.path.insert(0, str(BENCH))
    try:
        import bench_step_parts_hht
    finally:
        sys.path.remove(str(BENCH))
    return bench_step_parts_hht


def test_every_marker_is_a_statement_of_the_loop_body():
    prof = _profiler()
    src = prof._timed_source()  # raises naming the markers it did not find
    # one counter read per block boundary, plus the last block's close
    assert src.count("_c = cycles(); tsc[") == prof.N_BLOCKS
    assert src.count("_c0 = cycles()") == 1
    compile(src, "<run_steps_timed>", "exec")  # still Python after the insertions
