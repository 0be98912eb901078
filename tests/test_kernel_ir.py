"""The compiled kernels' time loops do no reference counting (checked in their LLVM IR).

numba counts references to arrays with atomic increments and decrements. Its pruning pass
removes most of them, but not those of an array passed to a function that has a loop inside a
branch or a return inside a loop; in a kernel's time loop that is a pair of atomic operations per
array and step, on a counter both threads of a batch share (the per-run rows are views of one
array). Before this was mended they took 15-20 % of a batch's time (``perf``: ``NRT_incref`` and
``NRT_decref`` of ``apply_fault``, ``accumulate`` and ``diverged``).

The test compiles kernels with an empty cache in fresh interpreters (numba shows no IR of a
kernel loaded from its cache; two interpreters side by side, each with a cache of its own, each
compiling some of the compositions, started as soon as the session has collected the test:
``conftest.py``'s ``early``), finds each one's time loop (the outermost natural loop around
the call of the block's RK4 step, once a step; the controller's step is compiled into it) and
every function called from it, and counts the calls to ``NRT_incref`` / ``NRT_decref`` in
them.
"""

import json
import os
import re
import subprocess
import sys

import pytest
from conftest import nice_command

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

_WORKER = r'''
import json, re, sys
sys.path.insert(0, sys.argv[1])
chosen = json.loads(sys.argv[2])                  # indices into the compositions below
from ftcanalysis import kernel
from ftcanalysis.scenarios import load_scenario
from ftcanalysis.simulator import simulate
from simulate import STAGES                       # bench/simulate.py: every stage switched on
every_stage = STAGES["sensors"] + STAGES["rotors"] + STAGES["wind"]
# one composition a call: a batch of several compiles them in forked processes, and numba then
# loads them from its cache
compositions = (([], "pid"), ([], "smc"), ([], "ndo-smc"), (every_stage, "pid"),
                (every_stage, "ndo-smc"))
for overrides, name in (compositions[i] for i in chosen):
    simulate(load_scenario("paper-fault-accel", overrides + ["duration=0.01"]), name)
out = {}
for disp in kernel._KERNELS.values():
    comp = open(sys.modules[disp.py_func.__module__].__file__).read().split("\n")[0]
    out[comp] = list(disp.inspect_llvm().values())[0]
print(json.dumps(out))
'''


def _functions(module):
    """name -> body text of every function defined in an LLVM module's text."""
    out = {}
    for chunk in re.split(r"\ndefine ", module)[1:]:
        name = re.search(r"@([^\s(]+)\(", chunk.split("\n")[0]).group(1)
        out[name] = chunk[:chunk.find("\n}")]
    return out


def _blocks(body):
    """label -> (text, successor labels) of a function's body."""
    text = body[body.index("{") + 1:]
    parts = re.split(r"\n([\w.$-]+):", "\n" + text)
    blocks = {}
    for label, block in zip(parts[1::2], parts[2::2]):
        term = block[max(block.rfind("\n  br "), block.rfind("\n  switch ")):]
        blocks[label] = (block, set(re.findall(r"label %([\w.$-]+)", term)))
    return blocks


def _natural_loops(blocks):
    """header -> set of labels, from the back edges of the dominator tree (Cooper, Harvey and
    Kennedy's iterative algorithm)."""
    entry = next(iter(blocks))
    order, seen, stack = [], {entry}, [(entry, iter(sorted(blocks[entry][1])))]
    while stack:
        label, successors = stack[-1]
        nxt = next(successors, None)
        if nxt is None:
            order.append(label)
            stack.pop()
        elif nxt not in seen:
            seen.add(nxt)
            stack.append((nxt, iter(sorted(blocks[nxt][1]))))
    rpo = order[::-1]
    index = {b: i for i, b in enumerate(rpo)}
    preds = {b: [p for p in rpo if b in blocks[p][1]] for b in rpo}
    idom = {entry: entry}

    def meet(a, b):
        while a != b:
            while index[a] > index[b]:
                a = idom[a]
            while index[b] > index[a]:
                b = idom[b]
        return a

    changed = True
    while changed:
        changed = False
        for b in rpo[1:]:
            done = [p for p in preds[b] if p in idom]
            new = done[0]
            for p in done[1:]:
                new = meet(p, new)
            if idom.get(b) != new:
                idom[b], changed = new, True

    def dominates(h, b):
        while b != h and b != entry:
            b = idom[b]
        return b == h

    loops = {}
    for b in rpo:
        for h in blocks[b][1]:
            if h in index and dominates(h, b):
                body, work = loops.setdefault(h, {h}), [b]
                while work:
                    n = work.pop()
                    if n not in body:
                        body.add(n)
                        work.extend(preds[n])
    return loops


def _refcounts(text):
    return len(re.findall(r"call void @NRT_(?:incref|decref)\(", text))


def test_natural_loops_of_a_small_function():
    body = """define void @f() {
entry:
  br label %outer
outer:
  br label %inner
inner:
  br i1 %c, label %inner, label %latch
latch:
  br i1 %d, label %outer, label %exit
exit:
  ret void
"""
    loops = _natural_loops(_blocks(body))
    assert loops == {"outer": {"outer", "inner", "latch"}, "inner": {"inner"}}


#: The compositions of ``_WORKER`` each interpreter compiles (about the same compile time).
_SHARES = ([2, 3], [0, 1, 4])


def _start_compiles(folder):
    """The two interpreters that compile the five kernels side by side, each with an empty
    cache of its own; they write the LLVM modules' text as JSON."""
    procs = []
    for k, share in enumerate(_SHARES):
        env = dict(os.environ, FTC_CACHE_DIR=str(folder / f"cache{k}"))
        env.pop("NUMBA_CACHE_DIR", None)
        with open(folder / f"out{k}", "w") as out, open(folder / f"err{k}", "w") as err:
            procs.append(subprocess.Popen(
                nice_command([sys.executable, "-c", _WORKER, os.path.join(ROOT, "bench"),
                              json.dumps(share)]),
                env=env, stdout=out, stderr=err, cwd=ROOT))
    return procs


def _compiled_modules(early):
    """Composition label -> LLVM module text of the five kernels."""
    folder, procs = early
    modules = {}
    for k, proc in enumerate(procs):
        assert proc.wait(timeout=1200) == 0, (folder / f"err{k}").read_text()[-3000:]
        modules.update(json.loads((folder / f"out{k}").read_text().strip().splitlines()[-1]))
    return modules


@pytest.mark.slow
@pytest.mark.early.with_args(_start_compiles)
def test_no_reference_counting_in_the_time_loop_of_any_composition(early):
    modules = _compiled_modules(early)
    assert len(modules) == 5
    counting = []
    for label, module in modules.items():
        functions = _functions(module)
        kernel = next(n for n in functions if "run_batch" in n and "cpython" not in n
                      and not n.startswith("cfunc"))
        blocks = _blocks(functions[kernel])
        steps = {b for b, (text, _) in blocks.items()
                 if re.search(r"call [^@\n]*@[^\s(]*rk4_block[^\s(]*\(", text)}
        assert steps, label
        # the outermost loop around the block's RK4 step: the kernel's loop over the steps of
        # its lanes, which holds the lanes' step (control, stages) and the block's
        loop = max((body for body in _natural_loops(blocks).values() if steps <= body),
                   key=len)
        text = "\n".join(blocks[b][0] for b in loop)
        if _refcounts(text):
            counting.append((label, "the time loop"))
        called, work = set(), [text]
        while work:                              # the block, the helpers not inlined
            new = set(re.findall(r"call [^@\n]*@([^\s(]+)\(", work.pop())) & set(functions)
            work.extend(functions[n] for n in new - called)
            called |= new
        assert any("rk4_block" in n for n in called), (label, sorted(called))
        # the built-in controllers' steps are compiled into the loop (ftcanalysis._jit.inlined)
        calls = [n for n in called if re.search(r"\d(?:pid|smc|ndo_smc)_step", n)]
        assert calls == [], (label, calls)
        counting += [(label, re.sub(r"B\d+v\d+.*", "", name)) for name in sorted(called)
                     if _refcounts(functions[name])]
    assert counting == []
