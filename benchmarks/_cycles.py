"""The processor's cycle counter inside numba, for the block profilers
(``bench_step_parts.py``, ``bench_step_parts_hht.py``)."""
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic


@intrinsic
def cycles(typingctx):
    """The processor's cycle counter (``llvm.readcyclecounter``), int64."""
    sig = types.int64()

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(64), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.readcyclecounter")
        return builder.call(fn, [])
    return sig, codegen


def compile_instrumented(module, source: str, name: str):
    """``source``, an instrumented copy of a function of ``module`` (the block profilers'
    generated run_steps), compiled in that module's namespace with :func:`cycles` added:
    the njit function ``name`` (not cached)."""
    ns = dict(vars(module))
    ns["cycles"] = cycles
    exec(compile(source, f"<{name}>", "exec"), ns)
    return njit(ns[name])
