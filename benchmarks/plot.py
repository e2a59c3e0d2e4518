#!/usr/bin/python3
"""Plot and tabulate upe's MLP benchmark JSON.

    /usr/bin/python3 benchmarks/plot.py results/*.json --png benchmarks/mlp_latency.png --table

Reads one or more --benchmark_format=json (or --benchmark_out) files from the
upe_bench* binaries. With repetitions it uses the median aggregate, otherwise
the single run. Benchmarks are named MLP/<impl>/batch:<n>/<hot|cold>, where
impl is upe-<backend>-<storage>, eigen-<isa>-f32 or torch-f32; the shipped
models' stages Stage/<stage>/<impl>/batch:<n>/<hot|cold> (--stages prints
them) and the end-to-end Retarget/<storage>/batch:<n>/<hot|cold> (--retarget).
"""
import argparse
import json
import re
import sys

NAME = re.compile(r"^MLP/([^/]+)/batch:(\d+)/(hot|cold)")
STAGE = re.compile(r"^Stage/([^/]+)/([^/]+)/batch:(\d+)/(hot|cold)")
RETARGET = re.compile(r"^Retarget/([^/]+)/batch:(\d+)/(hot|cold)")


def load_matching(paths, pattern):
    """{pattern groups: row}, medians when the file has repetitions."""
    rows = {}
    for path in paths:
        with open(path) as f:
            data = json.load(f)
        have_median = any(b.get("aggregate_name") == "median" for b in data["benchmarks"])
        for b in data["benchmarks"]:
            if have_median and b.get("aggregate_name") != "median":
                continue
            if not have_median and b.get("run_type") == "aggregate":
                continue
            m = pattern.match(b.get("run_name", b["name"]))
            if not m or b.get("error_occurred"):
                continue
            b["_file"] = path
            rows[m.groups()] = b
    return rows


STAGE_ORDER = ["f", "encoder", "offset_decoder", "offset_proj", "pose_decoder", "g", "ik"]
STORAGE_ORDER = ["f32", "f16", "bf16", "bf16-dot"]


def impl_key(impl):
    """upe first, by storage (f32, f16, bf16, bf16-dot), then the peers."""
    storage = next((s for s in reversed(STORAGE_ORDER) if impl.endswith("-" + s)), "")
    return (not impl.startswith("upe"), STORAGE_ORDER.index(storage) if storage else 9, impl)


def stage_table(paths, out):
    """One row per stage, batch and cache: µs per sample of every impl, upe's
    x bound (its own roofline) and the peers as a ratio to upe's fastest."""
    rows = load_matching(paths, STAGE)
    impls = sorted({k[1] for k in rows}, key=impl_key)
    upe = [i for i in impls if i.startswith("upe")]
    peers = [i for i in impls if not i.startswith("upe")]
    ratio_names = [f"{p.split('-')[0]} / upe f32" for p in peers] + [f"{p.split('-')[0]} / upe best" for p in peers]
    out.write("| stage | batch | cache | " + " | ".join(i.replace("upe-", "") for i in impls) + " | upe x bound |" +
              "".join(f" {n} |" for n in ratio_names) + "\n")
    out.write("|---|---:|---|" + "---:|" * len(impls) + "---|" + "---:|" * (2 * len(peers)) + "\n")
    stages = sorted({k[0] for k in rows}, key=lambda n: STAGE_ORDER.index(n) if n in STAGE_ORDER else 99)
    for cache in ("hot", "cold"):
        for batch in sorted({int(k[2]) for k in rows}):
            for st in stages:
                got = {i: rows.get((st, i, str(batch), cache)) for i in impls}
                if not any(got.values()):
                    continue
                t = {i: r["us_per_sample"] for i, r in got.items() if r}
                best = min((t[i] for i in upe if i in t), default=None)
                f32 = next((t[i] for i in upe if i in t and i.endswith("-f32")), None)
                cells = [f"{t[i]:.2f}" if i in t else "" for i in impls]
                xb = "/".join(f"{got[i]['x_bound']:.2f}" for i in upe if got.get(i))
                ratios = [f"{t[p] / f32:.2f}" if p in t and f32 else "" for p in peers]
                ratios += [f"{t[p] / best:.2f}" if p in t and best else "" for p in peers]
                out.write(f"| {st} | {batch} | {cache} | " + " | ".join(cells) + f" | {xb} |" +
                          "".join(f" {r} |" for r in ratios) + "\n")


def retarget_table(paths, out):
    """End-to-end per-character time and its stages (RetargetContext timing, wall clock)."""
    rows = load_matching(paths, RETARGET)
    keys = ["fk_norm_us", "f_us", "enc_us", "dec_us", "g_us", "ik_net_us", "refine_us"]
    out.write("| weights | batch | cache | µs per character | " + " | ".join(k[:-3] for k in keys) +
              " | refiner steps |\n")
    out.write("|---|---:|---|---:|" + "---:|" * len(keys) + "---:|\n")
    for cache in ("hot", "cold"):
        for batch in ("1", "64"):
            for storage in STORAGE_ORDER:
                r = rows.get((storage, batch, cache))
                if r is None:
                    continue
                out.write(f"| {storage} | {batch} | {cache} | {r['us_per_character']:.1f} | " +
                          " | ".join(f"{r[k]:.1f}" for k in keys) + f" | {r['refine_iterations']:.2f} |\n")


def load(paths):
    """{(impl, batch, cache): row} plus the machine context of each file; every
    row also records which file (which binary's run) it came from."""
    contexts = []
    for path in paths:
        with open(path) as f:
            contexts.append((path, json.load(f).get("context", {})))
    rows = {(impl, int(batch), cache): r for (impl, batch, cache), r in load_matching(paths, NAME).items()}
    return rows, contexts


def table(rows, out):
    impls = sorted({k[0] for k in rows}, key=lambda i: (not i.startswith("upe"), i))
    batches = sorted({k[1] for k in rows})
    out.write("| implementation | batch | cache | µs/sample | GFLOP/s | weight GB/s | bound | x bound |"
              " Eigen / this | LibTorch / this |\n")
    out.write("|---|---:|---|---:|---:|---:|---|---:|---:|---:|\n")
    for cache in ("hot", "cold"):
        for batch in batches:
            for impl in impls:
                r = rows.get((impl, batch, cache))
                if r is None:
                    continue
                t = r["us_per_sample"]
                label = r.get("label", "")
                bound = label.split("bound: ")[1].split(" ")[0] if "bound: " in label else ""
                ratios = []
                for peer in ("eigen", "torch"):
                    # Only against the peer measured in the same run (same JSON file).
                    p = None
                    if impl.startswith("upe"):
                        for (i, b, k), pr in rows.items():
                            if i.startswith(peer) and b == batch and k == cache and pr["_file"] == r["_file"]:
                                p = pr["us_per_sample"]
                    ratios.append(f"{p / t:.2f}" if p else "")
                out.write(f"| {impl} | {batch} | {cache} | {t:.2f} | {r['GFLOPs'] / 1e0:.0f} | {r['GBps']:.1f} |"
                          f" {bound} | {r['x_bound']:.2f} | {ratios[0]} | {ratios[1]} |\n")


def plot(rows, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 6))
    impls = sorted({k[0] for k in rows}, key=lambda i: (not i.startswith("upe"), i))
    colors = [plt.get_cmap("tab10")(i) for i in range(10)] + [plt.get_cmap("Dark2")(i) for i in range(8)]
    for n, impl in enumerate(impls):
        c = colors[n % len(colors)]
        style = "-" if impl.startswith("upe") else "--"
        # cold is only measured at batch 1 and 64: markers, no line between them
        for cache, ls, mk, fill in (("hot", style, "o", c), ("cold", "none", "s", "none")):
            pts = sorted((b, r["us_per_sample"]) for (i, b, k), r in rows.items() if i == impl and k == cache)
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], linestyle=ls, marker=mk, color=c, mfc=fill,
                        ms=7 if cache == "cold" else 5, label=f"{impl} ({cache})")
    # The roofline per sample for the f32 and 16-bit weight sizes (hot).
    names = {"f32": "f32 weights", "f16": "16-bit weights", "bf16-dot": "bf16-dot (dot-product peak)"}
    for storage, ls in (("f32", (0, (1, 3))), ("f16", (0, (5, 5))), ("bf16-dot", (0, (3, 1, 1, 1)))):
        first = rows[next(iter(rows))]["_file"]  # the first file given (the native run)
        impl = next((i for (i, _, _), r in rows.items()
                     if i.startswith("upe") and i.endswith(storage) and r["_file"] == first), None)
        if impl:
            pts = sorted((b, r["bound_us"]) for (i, b, k), r in rows.items() if i == impl and k == "hot")
            ax.plot([p[0] for p in pts], [p[1] for p in pts], color="grey", ls=ls, lw=1,
                    label=f"roofline bound, {names[storage]} (hot)")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.set_xticks([1, 4, 16, 64])
    ax.set_xticklabels(["1", "4", "16", "64"])
    ax.set_xlabel("batch size (samples per call)")
    ax.set_ylabel("µs per sample (median, one core)")
    ax.set_title("MLP 96-512-512-512-512-192 per-sample latency")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(png, dpi=120)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("json", nargs="+")
    ap.add_argument("--png", help="write the latency plot here")
    ap.add_argument("--table", action="store_true", help="print a markdown table of the MLP cases")
    ap.add_argument("--stages", action="store_true", help="print a markdown table of the stage cases")
    ap.add_argument("--retarget", action="store_true", help="print a markdown table of the end-to-end cases")
    args = ap.parse_args()
    if args.stages or args.retarget:
        if args.stages:
            stage_table(args.json, sys.stdout)
        if args.retarget:
            retarget_table(args.json, sys.stdout)
        return
    rows, contexts = load(args.json)
    if not rows:
        sys.exit("no MLP benchmarks in " + ", ".join(args.json))
    if args.table:
        for path, ctx in contexts:
            limits = {k: v for k, v in ctx.items() if k.startswith("upe_")}
            print(f"{path}: " + ", ".join(f"{k[4:]}={v}" for k, v in sorted(limits.items())))
        table(rows, sys.stdout)
    if args.png:
        plot(rows, args.png)


if __name__ == "__main__":
    main()
