#!/usr/bin/env python3
"""hw/mutate: the sweep's results as JSON (hw/build/mutants.json) and a summary on stdout.

Per mutant: id, module (the RTL file its first src tag names), instance (the flattened cell's
hierarchy), src, mode, the mutate command, result (killed / equivalent / survived), killed_by.
equivalent.txt, survivors.txt: lines "KEY<TAB>argument" ('#' comments): survivors argued
equivalent, and survivors not (yet) killed nor argued, each with what is known of it. KEY is the
mutate command without `-module` and `-cell` (the cell's name carries Yosys' global counters,
which move with any RTL edit; the src tags move only with an edit of their own file).
--pick K: one mutant of every K of the list, the last of its block neither file lists (the CI
sample). With --ci 1: fails unless every mutant run was killed and there are >= 20.
"""
import argparse
import datetime
import json
import re
import sys


def key(cmd):
    """The mutate command without -module and -cell (stable across edits of other files)."""
    return re.sub(r" -(module|cell) \S+", "", cmd.strip())


def known(path):
    d = {}
    for ln in open(path):
        if ln.strip() and not ln.startswith("#"):
            cmd, _, why = ln.rstrip("\n").partition("\t")
            d[key(cmd)] = why.strip()
    return d


def pick(a):
    """One mutant of every a.pick of Yosys' list: the last of its block no file lists."""
    cmds = [ln.rstrip("\n") for ln in open(a.list) if ln.startswith("mutate ")]
    if a.pick == 1:  # a sweep: every mutant, listed or not
        for i, c in enumerate(cmds, 1):
            print(f"{i}\t{c}")
        return
    listed = set(known(a.equivalent)) | set(known(a.survivors))
    static = {int(ln.split("\t")[0]) for ln in open(a.static) if ln.strip()} if a.static else set()
    for b in range(0, len(cmds) - a.pick + 1, a.pick):
        for i in range(b + a.pick, b, -1):
            if key(cmds[i - 1]) not in listed and i not in static:
                print(f"{i}\t{cmds[i - 1]}")
                break


def main():
    p = argparse.ArgumentParser()
    for o in ("--static", "--survivors", "--stride", "--list", "--results", "--equivalent", "--n", "--seed", "--yosys", "--cmd", "--times", "--json", "--ci", "--build"):
        p.add_argument(o)
    p.add_argument("--pick", type=int)
    a = p.parse_args()
    if a.pick:
        pick(a)
        return
    # list.tsv: the id in Yosys' list, a tab, the mutate command; results.tsv numbers them 1..m
    rows = [ln.rstrip("\n").split("\t", 1) for ln in open(a.list) if ln.strip()]
    res = {}
    for ln in open(a.results):
        f = ln.rstrip("\n").split("\t")
        res[int(f[0])] = (f[1], f[2] if len(f) > 2 else "", f[3] if len(f) > 3 else "")
    equiv, surv = known(a.equivalent), known(a.survivors)
    # static_equiv.py's no-ops, by the list's line numbers
    static = {}
    if a.static:
        for ln in open(a.static):
            i, _, why = ln.rstrip("\n").partition("\t")
            static[int(i)] = why
    muts = []
    for i, (lid, cmd) in enumerate(rows, 1):
        srcs = re.findall(r"-src (\S+)", cmd)
        mode = re.search(r"-mode (\S+)", cmd).group(1)
        cell = re.search(r"-cell (\S+)", cmd)
        cell = cell.group(1) if cell else ""
        # "$flatten\\fit.\\div.$hw/rtl/...": the instance path before the cell's own "$..." name
        lead = re.match(r"((?:\\?[A-Za-z_][\w\[\]]*\.)*)", cell.replace("$flatten", "", 1).lstrip("\\")).group(1)
        inst = ".".join(x.lstrip("\\") for x in lead.rstrip(".").split(".") if x) or "harris_core"
        mod = re.search(r"([A-Za-z_0-9]+)\.v:", srcs[0]).group(1) if srcs else "?"
        r, by, det = res.get(i, ("not run", "", ""))
        m = dict(id=int(lid), module=mod, instance=inst, src=srcs, mode=mode, command=cmd, result=r)
        if r == "killed":
            m["killed_by"] = by
            m["detail"] = det
        elif r == "survived" and int(lid) in static:
            m["result"] = "equivalent"
            m["argument"] = static[int(lid)]
        elif r == "survived" and key(cmd) in equiv:
            m["result"] = "equivalent"
            m["argument"] = equiv[key(cmd)]
        elif r == "survived" and key(cmd) in surv:
            m["known"] = surv[key(cmd)]
        muts.append(m)
    tot = {k: sum(1 for m in muts if m["result"] == k) for k in ("killed", "equivalent", "survived", "not run")}
    run = tot["killed"] + tot["equivalent"] + tot["survived"]
    nonequiv = tot["killed"] + tot["survived"]
    by = {}
    for m in muts:
        if m["result"] == "killed":
            k = m["killed_by"].split()[0] if m["killed_by"] else "?"
            by[k] = by.get(k, 0) + 1
    per_mod = {}
    for m in muts:
        d = per_mod.setdefault(m["module"], {"killed": 0, "equivalent": 0, "survived": 0, "not run": 0})
        d[m["result"]] += 1
    times = dict(zip(("yosys_s", "verilator_build_s", "ready_s", "sim_s", "total_s"), map(int, a.times.split(","))))
    out = dict(
        command=a.cmd, yosys=a.yosys, seed=int(a.seed), listed=int(a.n), stride=int(a.stride),
        mutants_run_by_this_command=len(rows),
        date=datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        build=a.build or "harris_core MAX_WIDTH 32, MAX_HEIGHT 16, MIN_SIZE 2, FIFO_DEPTH 4, NMS_LOG 1, flattened",
        totals=dict(run=run, **tot, killed_by=by,
                    score_nonequivalent=round(tot["killed"] / nonequiv, 4) if nonequiv else None),
        per_module=per_mod, times=times, mutants=muts)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
            f.write("\n")
    print(f"mutate: {run} of {len(rows)} mutants run (every {a.stride} of {a.n} listed, seed {a.seed}, {a.yosys}): {tot['killed']} killed "
          f"({', '.join(f'{k} {v}' for k, v in sorted(by.items()))}), {tot['equivalent']} equivalent, "
          f"{tot['survived']} survived" + (f"; score {100 * tot['killed'] / nonequiv:.1f}% of non-equivalent" if nonequiv else ""))
    print(f"mutate: times (s): {times}")
    for m in muts:
        if m["result"] == "survived" and "known" not in m:
            print(f"  survived {m['id']}: {m['module']} {m['src'][0] if m['src'] else ''} {m['mode']}: {m['command']}")
    if a.ci == "1":
        if tot["killed"] != len(rows) or len(rows) < 20:
            sys.exit(f"mutate: CI sample: {tot['killed']} of {len(rows)} killed (every one must be, and "
                     ">= 20; a survivor here is new since the sweep: kill it with a check, or run the "
                     "sweep and list it; hw/README.md, Mutation score)")
        print(f"mutate: CI sample: all {len(rows)} killed")


if __name__ == "__main__":
    main()
