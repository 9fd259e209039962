"""The report of a demo run: ``report/index.md`` and ``report/index.html`` with their PNGs.

Everything in the report is read from the run directory that ``us_train.demo`` filled
(``RUN/dataset.json``, ``RUN/bc``, ``RUN/quality``, ``RUN/post_opt``, ``RUN/models``,
``RUN/eval_breathing_{off,on}``, ``RUN/rust_eval``, ``RUN/timings.json``); nothing is
hard-coded but the reference paper's published numbers, which are labelled as such. A part
that is missing is reported as missing, not invented.

The page is built once as a list of blocks (heading, paragraph, table, image, code) and
rendered to Markdown and to a static HTML page, so both always say the same.

``python -m us_train.report --run runs/demo/default --out report``
"""

from __future__ import annotations

import argparse
import html
import json
import re
import shutil
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

#: Deng et al. 2021 (shared/reference/deng2021-method.md): quality-network accuracy, percent.
REFERENCE_QUALITY_ACC = {"train": 98.52, "val": 95.04}
#: Order of the policies in the comparison table.
POLICY_ORDER = ["pre-trained", "optimized", "sonographer"]
#: Row names of the policies in the comparison table.
POLICY_LABEL = {
    "pre-trained": "behaviour-cloned",
    "optimized": "post-optimized",
    "sonographer": "sonographer (reference)",
}
#: Files of the report directory this generator writes (and removes before writing).
OWNED_PREFIXES = ("bc_", "confidence_", "optimized_")
#: Frames in an image strip.
STRIP_FRAMES = 8


# -- blocks ------------------------------------------------------------------------------------
@dataclass
class Heading:
    """A section heading."""

    level: int
    text: str


@dataclass
class Para:
    """A paragraph (inline Markdown: only `code` and links [text](href) are used)."""

    text: str


@dataclass
class Table:
    """A table with a header row."""

    header: list[str]
    rows: list[list[str]]


@dataclass
class Image:
    """An image file relative to the report directory."""

    src: str
    alt: str


@dataclass
class Code:
    """A preformatted block."""

    text: str


Block = Heading | Para | Table | Image | Code


def to_markdown(blocks: list[Block]) -> str:
    """Markdown of the blocks."""
    out: list[str] = []
    for b in blocks:
        if isinstance(b, Heading):
            out.append("#" * b.level + " " + b.text)
        elif isinstance(b, Para):
            out.append(b.text)
        elif isinstance(b, Table):
            out.append("| " + " | ".join(b.header) + " |")
            out.append("|" + "|".join("---" for _ in b.header) + "|")
            out += ["| " + " | ".join(r) + " |" for r in b.rows]
        elif isinstance(b, Image):
            out.append(f"![{b.alt}]({b.src})")
        elif isinstance(b, Code):
            out.append("```\n" + b.text.rstrip("\n") + "\n```")
        out.append("")
    return "\n".join(out)


def _inline_html(text: str) -> str:
    """HTML of the inline Markdown the report uses: `code`, [text](href), **bold**."""
    s = html.escape(text, quote=False)
    s = re.sub(r"`([^`]+)`", r"<code>\1</code>", s)
    s = re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", s)
    return re.sub(r"\[([^\]]+)\]\(([^)\s]+)\)", r'<a href="\2">\1</a>', s)


def to_html(blocks: list[Block], title: str) -> str:
    """A static HTML page of the blocks (no scripts, no external resources)."""
    body: list[str] = []
    for b in blocks:
        if isinstance(b, Heading):
            body.append(f"<h{b.level}>{_inline_html(b.text)}</h{b.level}>")
        elif isinstance(b, Para):
            body.append(f"<p>{_inline_html(b.text)}</p>")
        elif isinstance(b, Table):
            head = "".join(f"<th>{_inline_html(h)}</th>" for h in b.header)
            rows = "".join(
                "<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in r) + "</tr>" for r in b.rows
            )
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        elif isinstance(b, Image):
            src, alt = html.escape(b.src), html.escape(b.alt)
            body.append(
                f'<figure><img src="{src}" alt="{alt}"><figcaption>{alt}</figcaption></figure>'
            )
        elif isinstance(b, Code):
            body.append(f"<pre>{html.escape(b.text)}</pre>")
    style = (
        "body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em;line-height:1.4}"
        "table{border-collapse:collapse;margin:1em 0}"
        "td,th{border:1px solid #bbb;padding:.25em .6em;text-align:right}"
        "th{background:#eee}td:first-child,td:nth-child(2){text-align:left}"
        "img{max-width:100%}pre{background:#f4f4f4;padding:.8em;overflow-x:auto}"
    )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{html.escape(title)}</title><style>{style}</style></head><body>\n"
        + "\n".join(body)
        + "\n</body></html>\n"
    )


# -- formatting --------------------------------------------------------------------------------
def pct(x: float | None) -> str:
    """A rate as a percentage (— when unknown)."""
    return "—" if x is None else f"{100.0 * float(x):.1f} %"


def num(x: float | None, fmt: str = ".2f", scale: float = 1.0) -> str:
    """A number (— when unknown)."""
    return "—" if x is None else format(float(x) * scale, fmt)


def _read_json(path: Path) -> Any | None:
    """The JSON at ``path``, or None if the file is missing."""
    return json.loads(path.read_text()) if path.exists() else None


# -- sections ----------------------------------------------------------------------------------
def dataset_section(ds: dict[str, Any] | None, acts: dict[str, Any] | None = None) -> list[Block]:
    """Dataset statistics from ``us-runtime inspect --json``."""
    blocks: list[Block] = [Heading(2, "Demonstrations")]
    if ds is None:
        return blocks + [Para("Not available: `dataset.json` (us-runtime inspect) is missing.")]
    eps = ds.get("episodes", [])
    samples = sum(int(e.get("samples", 0)) for e in eps)
    labels = ds.get("labels") or {}
    force = ds.get("force") or {}
    outcomes: dict[str, int] = {}
    for e in eps:
        outcomes[str(e.get("outcome"))] = outcomes.get(str(e.get("outcome")), 0) + 1
    phantoms = sorted({int(e["phantom_seed"]) for e in eps if "phantom_seed" in e})
    rows = [
        ["demonstrations (episodes)", str(len(eps))],
        ["samples (10 Hz)", str(samples)],
        ["acceptable (standard plane)", str(labels.get("acceptable", "—"))],
        ["not acceptable", str(labels.get("not_acceptable", "—"))],
        ["episode outcomes", ", ".join(f"{k}: {v}" for k, v in sorted(outcomes.items())) or "—"],
        ["phantom seeds", f"{phantoms[0]}–{phantoms[-1]}" if phantoms else "—"],
        [
            "mean / max normal force",
            f"{num(force.get('mean_normal_n'))} / {num(force.get('max_normal_n'))} N",
        ],  # fmt: skip
        [
            "file",
            f"`{ds.get('path', '?')}` ({ds.get('status', '?')}, "
            f"{int(ds.get('file_size', 0)) / 1e6:.1f} MB)",
        ],  # fmt: skip
    ]
    if acts is not None:
        dp = ", ".join(f"{1e3 * v:.2f}" for v in acts["mean_abs_dp_m"])
        rows.append(["mean abs dP (x, y, z)", f"{dp} mm"])
        rows.append(
            [
                "quaternion sign flips in dO",
                f"{acts['quaternion_sign_flips']} of {acts['samples']} samples "
                f"(orientation w in [{acts['min_abs_w']:.3f}, {acts['max_abs_w']:.3f}])",
            ]
        )
    blocks.append(Table(["", "value"], rows))
    if acts is not None and acts["quaternion_sign_flips"] > 0:
        blocks.append(
            Para(
                "The probe points almost straight down, so the orientation's w is near 0 and "
                "keeping w >= 0 flips the quaternion's sign now and then; the demonstrated "
                "dO = O[i+1] − O[i] of those samples is a jump of order 1, not a hand motion."
            )
        )
    blocks.append(
        Para(
            "Reference (Deng et al. 2021): 100 demonstrations, 21,221 samples, 4,055 of them "
            "acceptable. From `us-runtime inspect --json`."
        )
    )
    return blocks


def bc_section(run: Path, out: Path) -> list[Block]:
    """Behaviour-cloning results and the plots bc writes."""
    blocks: list[Block] = [Heading(2, "Behaviour cloning")]
    res = _read_json(run / "bc" / "results.json")
    if res is None:
        return blocks + [Para("Not available: `bc/results.json` is missing.")]
    blocks.append(
        Para(
            f"{res.get('train_samples', '?')} training and {res.get('val_samples', '?')} "
            f"validation samples (split by episode), {res.get('num_parameters', 0):,} "
            f"parameters. Validation loss (MSE in normalised action units): initial "
            f"{num(res.get('initial_val_loss'), '.4f')}, always-zero action "
            f"{num(res.get('zero_action_val_loss'), '.4f')}, best "
            f"{num(res.get('best_val_loss'), '.4f')} (epoch {res.get('best_epoch', '?')})."
        )
    )
    for name, alt in (
        ("loss_curves.png", "behaviour cloning: training and validation loss"),
        ("actions_val_episode.png", "demonstrated vs predicted actions, first validation episode"),
    ):
        src = run / "bc" / name
        if src.exists():
            shutil.copyfile(src, out / f"bc_{name}")
            blocks.append(Image(f"bc_{name}", alt))
    return blocks


def quality_section(run: Path) -> list[Block]:
    """Quality-network accuracy beside the reference's."""
    blocks: list[Block] = [Heading(2, "State-quality network")]
    res = _read_json(run / "quality" / "results.json")
    if res is None:
        return blocks + [Para("Not available: `quality/results.json` is missing.")]
    rows = []
    for split, label in (("train", "train"), ("val", "validation")):
        r = res.get(split) or {}
        rows.append(
            [
                label,
                str(r.get("samples", "—")),
                pct(r.get("accuracy")),
                pct(r.get("balanced_accuracy")),
                pct(r.get("majority_rate")),
                f"{REFERENCE_QUALITY_ACC[split]:.2f} %",
            ]
        )
    header = ["split", "samples", "accuracy", "balanced accuracy", "majority class", "reference"]
    blocks.append(Table(header, rows))
    blocks.append(
        Para(
            "Majority class: the accuracy of always answering the more frequent label, the "
            "floor an accuracy must beat. Reference: Deng et al. 2021, 98.52 % train / "
            "95.04 % validation."
        )
    )
    return blocks


def post_opt_section(run: Path) -> list[Block]:
    """Guided-exploration rounds."""
    blocks: list[Block] = [Heading(2, "Post-optimization with guided explorations")]
    rounds = _read_json(run / "post_opt" / "rounds.json")
    if not rounds:
        return blocks + [Para("Not available: `post_opt/rounds.json` is missing.")]
    rows = [
        [
            str(i + 1),
            str(r.get("labelled_states", "—")),
            pct(r.get("human_win_rate")),
            pct(r.get("tie_rate")),
            num(r.get("mean_reward_policy"), "+.4f"),
            num(r.get("mean_reward_human"), "+.4f"),
            pct(r.get("exploration_success_rate")),
            num(r.get("mean_final_distance_m"), ".1f", 1e3),
        ]
        for i, r in enumerate(rounds)
    ]
    header = ["round", "labelled states", "sonographer won", "ties", "mean r(policy)",
              "mean r(sonographer)", "exploration success", "final distance (mm)"]  # fmt: skip
    blocks.append(Table(header, rows))
    po_cfg = _read_json(run / "configs" / "post_opt.json") or {}
    tie_rule = (
        "states where the two rewards tie (q cannot tell the actions apart) get no label"
        if po_cfg.get("ties", "skip") == "skip"
        else "ties go to the sonographer"
    )
    executed = (
        "the scan went on with the winning action"
        if po_cfg.get("execute") == "winner"
        else "the scan went on with the policy's own action"
    )
    blocks.append(
        Para(
            "Per state, the policy's action and the sonographer's were both tried from the "
            "same simulator snapshot; the label is the one of higher reward "
            f"r = q(s') − q(s); {tie_rule}; {executed}."
        )
    )
    return blocks


def _row(tag: str, name: str, s: dict[str, Any]) -> list[str]:
    """One row of the comparison table."""
    return [
        tag,
        POLICY_LABEL.get(name, name),
        str(s.get("episodes", "—")),
        pct(s.get("success_rate")),
        pct(s.get("overshoot_rate")),
        num(s.get("mean_final_distance_m"), ".1f", 1e3),
        num(s.get("mean_final_angle_rad"), ".1f", 180.0 / np.pi),
        num(s.get("mean_steps_to_target"), ".1f"),
        num(s.get("max_peak_force_n"), ".1f"),
        num(s.get("mean_final_q"), ".2f"),
    ]


def verdict(summaries: dict[str, dict[str, Any]]) -> str:
    """One sentence comparing the optimized policy with the pre-trained one."""
    pre, opt = summaries.get("pre-trained"), summaries.get("optimized")
    if pre is None or opt is None:
        return "The comparison needs both the pre-trained and the optimized policy."
    ds = float(opt["success_rate"]) - float(pre["success_rate"])
    do = float(opt["overshoot_rate"]) - float(pre["overshoot_rate"])
    dd = float(opt["mean_final_distance_m"]) - float(pre["mean_final_distance_m"])
    if ds != 0:
        word = "better than" if ds > 0 else "worse than"
    elif do == 0 and dd == 0:
        word = "no different from"
    elif do <= 0 and dd <= 0:
        word = "better than"
    elif do >= 0 and dd >= 0:
        word = "worse than"
    else:  # less overshoot but farther from the target, or the other way round
        word = "not clearly better than"
    neither = float(opt["success_rate"]) == 0 and float(pre["success_rate"]) == 0
    return (
        f"the post-optimized policy is **{word}** the behaviour-cloned one "
        f"(success {pct(opt['success_rate'])} vs {pct(pre['success_rate'])}, overshoot "
        f"{pct(opt['overshoot_rate'])} vs {pct(pre['overshoot_rate'])}, final distance "
        f"{num(opt['mean_final_distance_m'], '.1f', 1e3)} vs "
        f"{num(pre['mean_final_distance_m'], '.1f', 1e3)} mm)"
        + ("; neither reaches and holds the target" if neither else "")
    )


def comparison_section(evals: dict[str, dict[str, Any] | None]) -> list[Block]:
    """The one table: every policy, breathing off and on, same phantoms and start poses."""
    blocks: list[Block] = [Heading(2, "Closed loop: behaviour-cloned vs post-optimized")]
    rows, notes = [], []
    for tag, ev in evals.items():
        if ev is None:
            notes.append(f"Breathing {tag}: not available (eval.json missing).")
            continue
        pols = ev["policies"]
        for name in [
            *[p for p in POLICY_ORDER if p in pols],
            *[p for p in pols if p not in POLICY_ORDER],
        ]:
            rows.append(_row(tag, name, pols[name]["summary"]))
        notes.append(
            f"Breathing {tag}: " + verdict({k: v["summary"] for k, v in pols.items()}) + "."
        )
    if not rows:
        return blocks + [Para(n) for n in notes]
    header = ["breathing", "policy", "scans", "success", "overshoot", "final distance (mm)",
              "final angle (°)", "steps to target", "peak force (N)", "final q"]  # fmt: skip
    blocks.append(Table(header, rows))
    first = next(ev for ev in evals.values() if ev is not None)
    c = first.get("config", {})
    blocks.append(
        Para(
            f"Held-out phantoms {c.get('phantom_seeds')} × {c.get('episodes_per_phantom', 1)} "
            f"start pose(s) each (start-pose seed {c.get('start_seed')}), at most "
            f"{c.get('max_steps')} control steps at 2 Hz; every policy scans the same phantoms "
            "from the same start poses. Success: an acceptable plane reached and held to the "
            "end of the scan; overshoot: q rose above 0.8 and later fell below 0.2; steps to "
            "target: first step of the final held run of acceptable states (mean over "
            "successful scans); final distance/angle: ground-truth error to the standard "
            "plane at the end (mean); peak force: largest normal force of all scans."
        )
    )
    blocks += [Para(n) for n in notes]
    return blocks


def _frames(path: Path) -> list[np.ndarray]:
    """Every frame of an MP4 as gray uint8 (empty if it cannot be read)."""
    import cv2

    cap = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, f = cap.read()
        if not ok:
            break
        frames.append(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY))
    cap.release()
    return frames


def write_strip(path: Path, frames: list[np.ndarray], q: list[float], title: str) -> None:
    """An image strip: STRIP_FRAMES frames evenly over the scan, each with its step and q."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(frames)
    idx = sorted({int(round(i)) for i in np.linspace(0, n - 1, min(STRIP_FRAMES, n))})
    peak = int(np.argmax(q[:n])) if q else 0
    if peak not in idx:  # the moment of highest confidence is the one the strip is about
        idx = sorted({*idx[:-1], peak} | {idx[-1]})
    ncols = min(5, len(idx))
    nrows = -(-len(idx) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(2.6 * ncols, 2.9 * nrows + 0.5), squeeze=False)
    for ax in axes.flat[len(idx) :]:
        ax.axis("off")
    for ax, i in zip(axes.flat, idx, strict=False):
        ax.imshow(frames[i], cmap="gray", vmin=0, vmax=255)
        qi = f"q={q[i]:.2f}" if i < len(q) else ""
        ax.set_title(f"step {i} ({i / 2:.1f} s)  {qi}", fontsize=9)
        ax.axis("off")
    fig.suptitle(textwrap.fill(title, 110), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def pick_episode(
    evals: dict[str, dict[str, Any] | None], policy: str, want: str
) -> tuple[str, int, dict[str, Any]] | None:
    """First scan of ``policy`` that overshoots (``want='overshoot'``) or stops at the target
    without overshooting (``want='target'``); breathing off is searched first."""
    for tag, ev in evals.items():
        if ev is None or policy not in ev["policies"]:
            continue
        for i, e in enumerate(ev["policies"][policy]["episodes"]):
            hit = e["overshoot"] if want == "overshoot" else (e["success"] and not e["overshoot"])
            if hit:
                return tag, i, e
    return None


def _strip_blocks(
    run: Path, out: Path, policy: str, tag: str, i: int, e: dict[str, Any], stem: str, what: str
) -> list[Block]:
    """Strip PNG + linked MP4 of scan ``i`` of ``policy`` in the breathing-``tag`` eval."""
    video = (
        run / f"eval_breathing_{tag}" / "videos" / f"{policy}_phantom{e['phantom_seed']}_{i}.mp4"
    )
    frames = _frames(video) if video.exists() else []
    desc = (
        f"{what[0].upper() + what[1:]}: phantom {e['phantom_seed']}, breathing {tag}, "
        f"{e['steps']} steps, success {e['success']}, overshoot {e['overshoot']}, final "
        f"distance {1e3 * e['final_distance_m']:.1f} mm"
    )
    if not frames:
        return [Para(desc + f" (video `{video}` not available, no strip).")]
    write_strip(out / f"{stem}.png", frames, list(e["q_trace"]), desc)
    shutil.copyfile(video, out / f"{stem}.mp4")
    return [
        Image(f"{stem}.png", desc),
        Para(f"Video: [{stem}.mp4]({stem}.mp4) (2 frames/s, one per control step)."),
    ]


def strips_section(run: Path, out: Path, evals: dict[str, dict[str, Any] | None]) -> list[Block]:
    """Image strips and videos of a behaviour-cloned overshoot and an optimized stop.

    Without an optimized scan that stops at the target, the optimized scan of the same
    phantom and start pose as the overshooting one is shown instead, labelled as such."""
    blocks: list[Block] = [Heading(2, "Scans: overshoot vs stopping at the target")]
    over = pick_episode(evals, "pre-trained", "overshoot")
    if over is None:
        blocks.append(
            Para(
                "No behaviour-cloned scan that overshoots: none of the pre-trained scans "
                "(breathing off or on) did (q above 0.8, then below 0.2)."
            )  # fmt: skip
        )
    else:
        tag, i, e = over
        what = "behaviour-cloned scan that overshoots"
        blocks += _strip_blocks(run, out, "pre-trained", tag, i, e, "bc_overshoot", what)
    stop = pick_episode(evals, "optimized", "target")
    if stop is not None:
        tag, i, e = stop
        what = "post-optimized scan that stops at the target"
        return blocks + _strip_blocks(run, out, "optimized", tag, i, e, "optimized_target", what)
    blocks.append(
        Para(
            "No post-optimized scan that stops at the target: none of the optimized scans "
            "(breathing off or on) reached an acceptable plane and held it to the end."
        )  # fmt: skip
    )
    if over is not None:
        tag, i, _ = over
        ev = evals[tag]
        eps = ev["policies"].get("optimized", {}).get("episodes", []) if ev else []
        if i < len(eps):
            what = "post-optimized scan of the same phantom and start pose (not at the target)"
            blocks += _strip_blocks(
                run, out, "optimized", tag, i, eps[i], "optimized_same_start", what
            )
    return blocks


def confidence_section(run: Path, out: Path, tags: list[str]) -> list[Block]:
    """Confidence-over-time plots eval writes, breathing off and on."""
    blocks: list[Block] = [Heading(2, "Confidence over time, pre-trained vs optimized")]
    for tag in tags:
        src = run / f"eval_breathing_{tag}" / "confidence.png"
        if src.exists():
            shutil.copyfile(src, out / f"confidence_breathing_{tag}.png")
            blocks.append(
                Image(
                    f"confidence_breathing_{tag}.png", f"q(s) over held-out scans, breathing {tag}"
                )
            )
        else:
            blocks.append(Para(f"Breathing {tag}: not available."))
    return blocks


def yes_no(v: Any) -> str:
    """yes / no / — of an optional flag."""
    return "—" if v is None else ("yes" if v else "no")


def rust_section(run: Path) -> list[Block]:
    """The Rust closed loop (exported ONNX networks in us-runtime), if it ran."""
    blocks: list[Block] = [Heading(2, "Rust closed loop (ONNX in us-runtime)")]
    res = _read_json(run / "rust_eval" / "rust_eval.json")
    if res is None:
        return blocks + [Para("Not available: the step did not run.")]
    if not res.get("available"):
        return blocks + [
            Para(f"Not available: {res.get('reason', 'no log was written')}"),
            Para(
                f"The step ran `us-runtime --config {res.get('config')}`; it stays in the "
                "pipeline and reports here once the Rust session runner works."
            ),
        ]
    ins = res["inspect"]
    eps = ins.get("episodes", [])
    summary = parse_session_summary(res.get("stdout", ""))
    scans = res.get("scans") or []
    rows = []
    for i, e in enumerate(eps):
        sm = summary.get(int(e.get("index", -1)), {})
        sc = scans[i] if i < len(scans) else {}
        rows.append(
            [
                str(e.get("index")),
                str(e.get("phantom_seed")),
                str(e.get("outcome")),
                str(e.get("samples")),
                num(e.get("duration_s"), ".1f"),
                yes_no(sc.get("success")),
                yes_no(sc.get("overshoot")),
                num(sm.get("distance_mm"), ".1f"),
                num(sm.get("angle_deg"), ".1f"),
                num(sc.get("final_q"), ".2f"),
                num(sm.get("peak_n"), ".1f"),
            ]  # fmt: skip
        )
    header = ["episode", "phantom", "outcome", "samples", "duration (s)", "success", "overshoot",
              "final distance (mm)", "final angle (°)", "final q", "peak force (N)"]  # fmt: skip
    blocks.append(Table(header, rows))
    converged = sum(1 for e in eps if e.get("outcome") == "converged")
    successes = sum(1 for sc in scans if sc.get("success"))
    force = ins.get("force") or {}
    blocks.append(
        Para(
            f"{successes} of {len(scans)} scans ended on an acceptable plane held to the end "
            f"(success as in the table above, from the logged labels); {converged} of "
            f"{len(eps)} episodes ended as converged (q high and actions small, the runner's "
            f"own stop). Max normal force in the log {num(force.get('max_normal_n'))} N. "
            f"From the log `{res.get('log')}` (`us-runtime inspect --json`, `us_py.read_log`) "
            "and the runner's summary. Held-out phantoms, but start poses from the runner's "
            "own seed stream, so the scans are not the same ones as the Python evaluation."
        )
    )
    return blocks


#: One episode row of the ``us-runtime --config`` summary:
#: ep, phantom, outcome, steps, samples, dist mm, angle deg, peak N, limit ticks.
_SESSION_ROW = re.compile(
    r"^\s*(\d+)\s+(\d+)\s+(\S+)\s+(\d+)\s+(\d+)\s+([-\d.]+)\s+([-\d.]+)\s+([-\d.]+)\s+(\d+)\s*$"
)


def parse_session_summary(text: str) -> dict[int, dict[str, Any]]:
    """Episode rows of the Rust session summary, by episode index (empty if none parse)."""
    rows = {}
    for ln in text.splitlines():
        m = _SESSION_ROW.match(ln)
        if m:
            rows[int(m.group(1))] = {
                "phantom_seed": int(m.group(2)),
                "outcome": m.group(3),
                "steps": int(m.group(4)),
                "distance_mm": float(m.group(6)),
                "angle_deg": float(m.group(7)),
                "peak_n": float(m.group(8)),
            }
    return rows


def timing_section(run: Path, timings: dict[str, Any] | None) -> list[Block]:
    """Wall time of every stage and the exact commands."""
    blocks: list[Block] = [Heading(2, "Wall time and how to reproduce")]
    if not timings:
        return blocks + [Para("Not available: timings.json is missing.")]
    stages = timings.get("stages", {})
    rows = [[k, f"{v:.1f}"] for k, v in stages.items()]
    total = sum(float(v) for v in stages.values())
    rows.append(["**whole demo** (record → report)", f"**{total:.1f}**"])
    blocks.append(Table(["stage", "wall time (s)"], rows))
    blocks.append(Para("Measured on the machine that ran it; `make setup` (build) not included."))
    cwd = str(Path.cwd()) + "/"
    cmds = [
        f"make demo SCALE={timings.get('scale', 'default')}   # all of the below, then the report"
    ]
    for lst in timings.get("commands", {}).values():
        cmds += [c.replace(cwd, "") for c in lst]
    cmds.append(f"python -m us_train.report --run {run} --out REPORT_DIR")
    blocks.append(Code("\n".join(cmds)))
    return blocks


def build(run: Path, out: Path, timings: dict[str, Any] | None = None) -> list[Block]:
    """The report's blocks; writes the PNGs and MP4s it references into ``out``."""
    run, out = Path(run), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for old in [*out.glob("*.png"), *out.glob("*.mp4")]:
        if old.name.startswith(OWNED_PREFIXES):  # a figure of an earlier run must not linger
            old.unlink()
    if timings is None:
        timings = _read_json(run / "timings.json")
    evals = {tag: _read_json(run / f"eval_breathing_{tag}" / "eval.json") for tag in ("off", "on")}
    scale = (timings or {}).get("scale", "?")
    blocks: list[Block] = [
        Heading(1, f"us — Deng et al. 2021 reproduced end to end (scale: {scale})"),
        Para(
            "Simulated robotic ultrasound: sonographer demonstrations → behaviour cloning → "
            "state-quality network → post-optimization with guided explorations → ONNX export "
            "→ closed-loop evaluation on held-out phantoms. Every number below was measured by "
            f"this run (`{run}`); the reference's numbers are labelled as such."
        ),
    ]
    blocks += dataset_section(
        _read_json(run / "dataset.json"), _read_json(run / "dataset_actions.json")
    )
    blocks += bc_section(run, out)
    blocks += quality_section(run)
    blocks += post_opt_section(run)
    blocks += comparison_section(evals)
    blocks += confidence_section(run, out, list(evals))
    blocks += strips_section(run, out, evals)
    blocks += rust_section(run)
    blocks += timing_section(run, timings)
    return blocks


def generate(run: str | Path, out: str | Path, timings: dict[str, Any] | None = None) -> Path:
    """Writes ``out/index.md`` and ``out/index.html``; returns the Markdown path."""
    out = Path(out)
    blocks = build(Path(run), out, timings)
    (out / "index.md").write_text(to_markdown(blocks))
    (out / "index.html").write_text(to_html(blocks, "us — demo report"))
    return out / "index.md"


def main(argv: list[str] | None = None) -> None:
    """Entry point of ``python -m us_train.report``."""
    p = argparse.ArgumentParser(prog="us_train.report", description=__doc__.split("\n\n")[0])
    p.add_argument("--run", required=True, help="run directory of us_train.demo")
    p.add_argument("--out", required=True, help="report directory")
    a = p.parse_args(argv)
    if not Path(a.run).is_dir():
        raise SystemExit(f"report: run directory {a.run} does not exist")
    print(generate(a.run, a.out))


if __name__ == "__main__":
    main()
