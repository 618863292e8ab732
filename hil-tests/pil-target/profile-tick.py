# Where a timed tick's instructions go: a gdb script for the PIL image.
#
# Single-steps chosen calls of `tick_into` (the timed tick) from its first
# instruction to its return and counts the instructions per function and
# per stage of the chain; the total is an independent check of the SysTick
# count. Needs gdb-multiarch (Debian), llvm-symbolizer (Debian `llvm`) and a
# QEMU started with `-s -S` in a kept PIL session directory (docs/pil.md):
#
#   PIL_TICKS='normal=20,40,60;limiting=500;first=1200' gdb-multiarch -q -batch \
#       -x hil-tests/pil-target/profile-tick.py \
#       target/pil/thumbv7em-none-eabihf/release/gfm-pil-target
#
# PIL_TICKS are indices among the *timed* ticks of the session (0 is the
# first tick after its one `TIMING` request), in named groups separated by
# `;` (a bare list `0,400,900` is one group per tick). Each timed tick is
# one call of `timed`, which calls `tick_into` R times on identical copies;
# the first of them is profiled. (The `TIMING` request itself is the first
# call of `timed`.) Per group it prints the mean instructions per function
# and per stage; `PIL_STAGES_MD=path` also writes the stage table, one
# column per group, as Markdown.
#
# Stages: every instruction is attributed through its inlining chain (the
# image is built with `debug = true`): the innermost frame that is a
# transform, `sin_cos`/`wrap_angle`, a limit or the state guard names the
# stage; otherwise the block called from the tick's chain
# (`Controller::run_tick`) does (power loops, VA, feedforward, PI,
# supervisor); code of the chain itself is classified by its source line,
# and code outside it (the call, the output's store) counts for
# `tick_into`. An instruction of a library routine (`floorf`, `sqrtf`, ...)
# counts for the stage whose call reached it.
# The sample's largest phase-current magnitude (`peak_of`), which the
# measurement check and the phase-peak limit share, counts with the check
# ("supervisor, ramp, PLL").

import collections
import json
import os
import re
import subprocess

import gdb

port = os.environ.get("PIL_GDB_PORT", "1234")
spec = os.environ.get("PIL_TICKS", "0")
if "=" in spec:
    groups = []
    for part in spec.split(";"):
        name, ticks = part.split("=")
        groups.append((name.strip(), [int(t) for t in ticks.split(",")]))
else:
    groups = [(f"timed tick {t}", [int(t)]) for t in spec.split(",")]

elf = gdb.current_progspace().filename

gdb.execute("set pagination off")
gdb.execute("set confirm off")
gdb.execute(f"target remote :{port}")
# `*` : a function's first instruction, not the end of its prologue.
harness = gdb.Breakpoint("*gfm_pil_target::timed")
harness.silent = True
tick_into = gdb.Breakpoint("*gfm_pil_target::tick_into")
tick_into.silent = True
tick_into.enabled = False


def function_of(pc):
    s = gdb.execute(f"info symbol {pc}", to_string=True).split(" in section")[0]
    s = re.sub(r" \+ \d+$", "", s)
    return re.sub(r"::h[0-9a-f]{16}$", "", s)


def clean(name):
    name = re.sub(r"::h[0-9a-f]{16}$", "", name)
    return name.replace("$LT$", "<").replace("$GT$", ">")


# Stage of the innermost frame, wherever it was inlined.
INNER = [
    (r"::sin_cos$|::wrap_angle$", "sin/cos, angle wrap"),
    (r"::transforms::", "transforms (Clarke, Park, inverse)"),
    (r"::clamp_norm$|VirtualAdmittance<T>::limit$|::tracked$|::reference_for$", "limits"),
    (r"ControllerState<T>::is_finite$", "output guard"),
    (r"Controller<T>::supervise$|Controller<T>::classify$", "supervisor, ramp, PLL"),
]
# Stage of the block called from the tick's chain.
OUTER = [
    (r"PowerLoopGains<T>::", "power loops"),
    (r"VirtualAdmittance<T>::tick$", "virtual admittance"),
    (r"VirtualAdmittance<T>::steady_state$|FeedforwardFilter<T>::steady_state$", "priming (first tick)"),
    (r"FeedforwardFilter<T>::", "feedforward"),
    (r"CurrentController<T>::tick$", "PI + decoupling"),
    (r"Ramp<T>::|RestartBudget::|Controller<T>::measurements_ok$|Controller<T>::supervise$|Pll<T>::|safe_output$|::peak_of$", "supervisor, ramp, PLL"),
    (r"PhasePeakLimit<T>::|PhasePeakState<T>::", "limits"),
    (r"::is_finite$", "output guard"),
    (r"::min2$|::max2$|::clamp$", "modulation"),
]
# Code of the chain itself, by its source line.
LINES = [
    (r"let status|Status::Limiting|Output \{|gates_enabled|e_ref_dq_v|current: i_limited|voltage: v_limited", "status and output"),
    (r"telemetry|\btm\.|theta_rad: pq|omega_rad_s: pq|e_pu: pq|p_pu: pq|q_pu: pq|i_dq_a|v_dq_v|i_ref_dq_a|i_va_dq_a", "telemetry"),
    (r"outputs|NonFiniteState|is_finite", "output guard"),
    (r"duty|max2|min2|v0|inv_vdc|e_abc|rotor_out|delay_compensation", "modulation"),
    (r"i_track|track_limited|i_limited|current_limited|va_limited|i_r = ", "limits"),
    (r"e_max|self\.pi\.tick", "PI + decoupling"),
    (r"primed|steady_state|Feedforward::Off|integ = v", "priming (first tick)"),
    (r"ramp|p_r_pu|q_r_pu|restarts|mode|fault|check|steady|measurements_ok|supervise|Supervisor|safe_output|wait_left|pll", "supervisor, ramp, PLL"),
    (r"inv_v_base|i_base|v_base|self\.power\.tick|v_r = |pq", "power loops"),
    (r"rotor|sin_cos", "sin/cos, angle wrap"),
    (r"park|clarke", "transforms (Clarke, Park, inverse)"),
]
ORDER = [
    "supervisor, ramp, PLL",
    "sin/cos, angle wrap",
    "transforms (Clarke, Park, inverse)",
    "power loops",
    "priming (first tick)",
    "virtual admittance",
    "feedforward",
    "limits",
    "PI + decoupling",
    "modulation",
    "output guard",
    "telemetry",
    "status and output",
    "prologue, spills, moves",
    "call and output store (tick_into)",
]

CHAIN = "::controller::Controller<T>::run_tick"
OLD_CHAIN = "::controller::Controller<T>::tick"

source_lines = {}


# `PIL_SOURCE_MAP=old=new`: read the sources from `new` where the image's
# debug information says `old` (profiling an image built from another tree).
source_map = os.environ.get("PIL_SOURCE_MAP", "=").split("=", 1)


def line_text(path, line):
    if source_map[0] and path.startswith(source_map[0]):
        path = source_map[1] + path[len(source_map[0]):]
    if path not in source_lines:
        try:
            with open(path) as f:
                source_lines[path] = f.read().split("\n")
        except OSError:
            source_lines[path] = []
    lines = source_lines[path]
    return lines[line - 1] if 0 < line <= len(lines) else ""


def stage_of(chain):
    """`chain`: the inlining chain of one address, innermost first."""
    names = [clean(f["FunctionName"]) for f in chain]
    if not names:
        return "prologue, spills, moves"
    # The chain is `Controller::run_tick` (on images before it, `tick`),
    # inlined into `tick_into` or called from it.
    top = next((k for k, n in enumerate(names) if n.endswith(CHAIN)), None)
    if top is None:
        top = next((k for k, n in enumerate(names) if n.endswith(OLD_CHAIN)), None)
    if top is None and names[-1].endswith("tick_into"):
        return "call and output store (tick_into)"
    for name in names:
        for pattern, stage in INNER:
            if re.search(pattern, name):
                return stage
    if top is None:
        return "prologue, spills, moves"
    if top > 0:
        for pattern, stage in OUTER:
            if re.search(pattern, names[top - 1]):
                return stage
    frame = chain[top]
    text = line_text(frame["FileName"], frame["Line"])
    for pattern, stage in LINES:
        if re.search(pattern, text):
            return stage
    return "prologue, spills, moves"


def symbolize(pcs):
    out = subprocess.run(
        ["llvm-symbolizer", "--output-style=JSON", "--inlining", f"--obj={elf}"]
        + [hex(pc) for pc in pcs],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    result = {}
    for line in out.splitlines():
        if line.strip():
            for entry in json.loads(line) if line.startswith("[") else [json.loads(line)]:
                result[int(entry["Address"], 16)] = entry["Symbol"]
    return result


def profile(tick, calls):
    """Steps timed tick `tick`; returns ({attributed pc: count}, {function: count}, calls)."""
    call = tick + 2
    harness.ignore_count = call - calls - 1
    gdb.execute("continue", to_string=True)
    tick_into.enabled = True
    gdb.execute("continue", to_string=True)
    tick_into.enabled = False
    ret = int(gdb.parse_and_eval("$lr")) & ~1
    per_pc = collections.Counter()
    per_function = collections.Counter()
    site = None
    while True:
        pc = int(gdb.parse_and_eval("$pc"))
        if pc == ret:
            break
        f = clean(function_of(pc))
        per_function[f] += 1
        if f.endswith(OLD_CHAIN) or f.endswith("tick_controller") or f.endswith("tick_into"):
            site = pc
        # A library routine counts where it was called from.
        per_pc[site if site is not None else pc] += 1
        gdb.execute("stepi", to_string=True)
    return per_pc, per_function, call


calls = 0
todo = sorted({t for _, ticks in groups for t in ticks})
results = {}
for tick in todo:
    per_pc, per_function, calls = profile(tick, calls)
    results[tick] = (per_pc, per_function)

chains = symbolize(sorted({pc for per_pc, _ in results.values() for pc in per_pc}))
columns = []
for name, ticks in groups:
    stages = collections.Counter()
    functions = collections.Counter()
    for t in ticks:
        per_pc, per_function = results[t]
        for pc, n in per_pc.items():
            stages[stage_of(chains.get(pc, []))] += n
        functions.update(per_function)
    k = len(ticks)
    total = sum(stages.values()) / k
    print(f"{name} ({k} ticks): {total:.1f} instructions")
    for f, n in functions.most_common():
        print(f"  {n / k:7.1f}  {n / k / total:6.1%}  {f}")
    print("  by stage:")
    for s in ORDER + sorted(set(stages) - set(ORDER)):
        if stages[s]:
            print(f"  {stages[s] / k:7.1f}  {stages[s] / k / total:6.1%}  {s}")
    columns.append((name, k, total, stages))

dump = os.environ.get("PIL_PC_DUMP")
if dump:
    with open(dump, "w") as f:
        for t in todo:
            for pc, n in sorted(results[t][0].items()):
                chain = chains.get(pc, [])
                where = " <- ".join(
                    f"{clean(c['FunctionName']).split('::')[-1]}:{c['Line']}" for c in chain
                )
                f.write(f"{t} {pc:#x} {n} {stage_of(chain)} | {where}\n")

md = os.environ.get("PIL_STAGES_MD")
if md:
    with open(md, "w") as f:
        f.write("| stage | " + " | ".join(f"{n} ({t:.0f})" for n, _, t, _ in columns) + " |\n")
        f.write("|---|" + "---:|" * len(columns) + "\n")
        for s in ORDER:
            if any(c[3][s] for c in columns):
                cells = [f"{c[3][s] / c[1]:.0f}" if c[3][s] else "" for c in columns]
                f.write(f"| {s} | " + " | ".join(cells) + " |\n")

gdb.execute("kill")
