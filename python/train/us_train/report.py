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
import math
import re
import shutil
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from us_train.stats import wilson_interval

#: Deng et al. 2021 (shared/reference/deng2021-method.md): quality-network accuracy, percent.
REFERENCE_QUALITY_ACC = {"train": 98.52, "val": 95.04}
#: Order of the policies in the comparison table.
POLICY_ORDER = ["pre-trained", "optimized", "memory+dagger", "searching", "sonographer"]
#: Row names of the policies in the comparison table.
POLICY_LABEL = {
    "pre-trained": "behaviour-cloned",
    "optimized": "post-optimized",
    "memory+dagger": "memory + DAgger (ours)",
    "breathing ensemble": "breathing ensemble (ours: three 1 s memory policies)",
    "searching": "searching sonographer (DAgger's teacher)",
    "sonographer": "sonographer (reference)",
}
#: Files of the report directory this generator writes (and removes before writing).
OWNED_PREFIXES = (
    "bc_", "confidence_", "optimized_", "success_", "experiment_", "breathing_", "dagger_",
)  # fmt: skip
#: Committed results of the experiment scripts (bench/experiments) the report shows, labelled
#: as such: the learning curve and the oracle row (issue #13, items 4 and 6), the peers (#17).
FIGURES = Path(__file__).resolve().parents[3] / "docs" / "figures"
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
            + (
                " This network trained its front with the head, end to end "
                "(`QualityConfig.train_front`); the reference trains the head on the policy's "
                "frozen front."
                if res.get("train_front")
                else " As in the reference, the head trained on the policy's frozen front."
            )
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


#: The evaluations of a run: tag -> (directory under the run, label in the tables).
EVALS = {
    "off": ("eval_breathing_off", "breathing off"),
    "far": ("eval_far", "starts beyond training"),
    "on": ("eval_breathing_on", "free breathing"),
    "hold": ("eval_breath_hold", "breath-hold protocol"),
    "hand_on": ("eval_hand_breathing", "free breathing, hand's 10 Hz loop"),
    "hand_hold": ("eval_hand_breath_hold", "breath hold, hand's 10 Hz loop"),
    # The 10 Hz breathing policy (`make demo BREATHING=1`, bench/experiments/breathing_demo.sh).
    "on_10hz": ("breathing_10hz/ensemble/breathing_on", "free breathing, policy's 10 Hz loop"),
    "hold_10hz": ("breathing_10hz/ensemble/breath_hold", "breath hold, policy's 10 Hz loop"),
}
#: Evaluations of optional stages: left out of the report where the run has none.
OPTIONAL_EVALS = ("on_10hz", "hold_10hz")
#: The breathing evaluations (the breathing section's table).
BREATHING_EVALS = ("on", "hold", "hand_on", "hand_hold", "on_10hz", "hold_10hz")
#: Failure modes of the taxonomy, as the eval names them, with their column titles.
FAILURE_LABEL = {
    "lost_contact": "lost contact",
    "passed_it": "found it, passed it",
    "drifted_off": "drifted off",
    "oscillated": "oscillated",
    "never_found": "never found it",
    "stopped_short": "stopped short",
}


def ci(s: dict[str, Any]) -> str:
    """Success rate with its 95 % Wilson interval."""
    lo, hi = s.get("success_ci95") or (None, None)
    if lo is None:
        return pct(s.get("success_rate"))
    return f"{pct(s.get('success_rate'))} [{100 * lo:.0f}-{100 * hi:.0f}]"


def _row(label: str, name: str, s: dict[str, Any]) -> list[str]:
    """One row of the comparison table."""
    deg = 180.0 / np.pi
    return [
        label,
        POLICY_LABEL.get(name, name),
        str(s.get("episodes", "—")),
        ci(s),
        pct(s.get("overshoot_rate")),
        num(s.get("median_final_distance_m"), ".1f", 1e3),
        num(s.get("median_final_angle_rad"), ".1f", deg),
        num(s.get("mean_final_distance_m"), ".1f", 1e3),
        num(s.get("mean_steps_to_target"), ".1f"),
        num(s.get("max_peak_force_n"), ".1f"),
        num(s.get("mean_final_q"), ".2f"),
    ]


def _ordered(pols: dict[str, Any]) -> list[str]:
    return [*[p for p in POLICY_ORDER if p in pols], *[p for p in pols if p not in POLICY_ORDER]]


def verdict(ev: dict[str, Any], a: str = "pre-trained", b: str = "optimized") -> str | None:
    """One sentence comparing policy ``b`` with ``a`` on the same scans (None: either is
    missing from this evaluation)."""
    pols = ev["policies"]
    if a not in pols or b not in pols:
        return None
    sa, sb = pols[a]["summary"], pols[b]["summary"]
    pair = (ev.get("pairs") or {}).get(f"{a} vs {b}")
    if pair is None:
        return "No paired comparison in this evaluation."
    mc, d = pair["mcnemar"], pair["final_distance_diff_m"]
    p = float(mc["p"])
    if p < 0.05:
        word = "better than" if mc["b_only"] > mc["a_only"] else "worse than"
    else:
        word = "not distinguishable from"
    la, lb = POLICY_LABEL.get(a, a), POLICY_LABEL.get(b, b)
    return (
        f"the {lb} policy is **{word}** the {la} one on the same scans "
        f"(success {pct(sb['success_rate'])} vs {pct(sa['success_rate'])}; it alone succeeded "
        f"on {mc['b_only']} scans, the {la} one alone on {mc['a_only']}: McNemar exact "
        f"p = {p:.3g}; final distance {la} minus {lb} "
        f"{1e3 * d['mean']:+.1f} mm, 95 % bootstrap interval [{1e3 * d['lo']:+.1f}, "
        f"{1e3 * d['hi']:+.1f}])"
    )


def dagger_section(run: Path, out: Path) -> list[Block]:
    """DAgger rounds of the policy with memory: what each explored, and which policy is kept."""
    res = _read_json(run / "dagger" / "results.json")
    if res is None:
        return []  # a scale without the policy with memory
    blocks: list[Block] = [Heading(2, "DAgger rounds (the policy with memory)")]
    val = {v["round"]: v for v in (res.get("validation") or {}).get("per_round", [])}
    n_val = (res.get("validation") or {}).get("scans")
    selected = res.get("selected_round")

    mean = res.get("mean")

    def validation(r: int | str) -> list[str]:
        v = mean if r == "mean" else val.get(r)
        if v is None or "validation_successes" not in v or not n_val:
            return ["—", "—"]
        lo, hi = wilson_interval(int(v["validation_successes"]), int(n_val))
        rate = f"{pct(v['validation_success_rate'])} [{100 * lo:.0f}-{100 * hi:.0f}]"
        return [rate, num(v["validation_median_final_distance_m"], ".1f", 1e3)]

    rows = []
    if 0 in val:
        start = ["0 (start)", "—", "—", "—", "—", "—", *validation(0), "—"]
        rows.append([*start, "yes" if selected == 0 else ""])
    for e in res.get("rounds", []):
        r = int(e["round"])
        rows.append(
            [
                str(r),
                num(e.get("beta"), ".3f"),
                str(e.get("labelled_states", "—")),
                str(e.get("pushed_scans", "—")),
                pct(e.get("exploration_success_rate")),
                num(e.get("direction_cosine"), ".2f"),
                *validation(r),
                _round_wall_times(e),
                "yes" if selected == r else "",
            ]
        )
    if mean:
        span = mean["averaged_rounds"]
        rows.append(
            [f"mean of rounds {span[0]}-{span[-1]} (weights)", "—", "—", "—", "—", "—",
             *validation("mean"), "—", "yes" if selected == "mean" else ""]
        )  # fmt: skip
    header = ["round", "β (teacher executes)", "labelled states", "pushed scans",
              "explored success",
              "policy/teacher direction cosine", "validation success [95 % CI]",
              "validation median final distance (mm)", "rollouts / retraining (s)",
              "kept"]  # fmt: skip
    blocks.append(Table(header, rows))
    if val and n_val:
        from us_train import plots

        name = "dagger_rounds.png"
        pts = [(r, int(v["validation_successes"]), int(n_val)) for r, v in sorted(val.items())]
        mean_pt = (
            (int(mean["validation_successes"]), int(n_val))
            if mean and "validation_successes" in mean
            else None
        )
        plots.plot_dagger_rounds(out / name, pts, selected, mean_pt)
        seeds = res["validation"].get("phantom_seeds", ["?", "?"])
        kept = "the mean of the rounds" if selected == "mean" else f"round {selected}"
        blocks.append(Image(name, "validation success per DAgger round"))
        blocks.append(
            Para(
                f"Each policy of the sequence scanned the same {n_val} validation scans "
                f"(phantoms {seeds[0]}-{seeds[1]}: never drawn for training, not the held-out "
                f"ones below) alone; the one kept ({kept}) is the best there "
                "(Ross et al. 2011 bound the best policy of the sequence, not the last"
                + ("; the mean of the rounds' weights is one more candidate" if mean else "")
                + "). "
                "Explored success is the round's own scans, where the teacher executed "
                "with probability β." + pushes_sentence(run, res.get("rounds", []))
            )
        )
    return blocks


def _round_wall_times(entry: dict[str, Any]) -> str:
    """A DAgger round's wall times, rollouts / retraining (runs before they were kept: —)."""
    if "rollout_s" not in entry or "retrain_s" not in entry:
        return "—"
    return f"{entry['rollout_s']:.0f} / {entry['retrain_s']:.0f}"


def pushes_sentence(run: Path, rounds: list[dict[str, Any]]) -> str:
    """How DAgger's pushed scans were pushed (its config's ``push_*``), or "" if none were."""
    cfg = _read_json(run / "configs" / "dagger.json") or {}
    if not any(e.get("pushed_scans") for e in rounds) or "push_translation_m" not in cfg:
        return ""
    return (
        " A pushed scan was moved off its course once (DART's noise injection, Laskey et al. "
        f"2017): from a random step in 0-{int(cfg['push_latest_start']) - 1}, for "
        f"{cfg['push_steps']} steps, by up to {1e3 * cfg['push_translation_m']:.0f} mm across "
        f"the beam and {math.degrees(cfg['push_tilt_rad']):.0f}° of tilt instead of the "
        "executed action, the teacher labelling every state, the way back included."
    )


def comparison_section(evals: dict[str, dict[str, Any] | None]) -> list[Block]:
    """The policies on the same held-out scans: rates with intervals, paired tests, the
    failure taxonomy and success by the start's direction."""
    from us_train.train.eval import TEACHERS

    blocks: list[Block] = [Heading(2, "Closed loop: the policies on the same held-out scans")]
    rows, pair_rows, fail_rows, side_rows, notes = [], [], [], [], []
    for tag, ev in evals.items():
        label = EVALS.get(tag, (tag, tag))[1]
        if ev is None:
            notes.append(f"{label[0].upper() + label[1:]}: not available (eval.json missing).")
            continue
        pols = ev["policies"]
        for name in _ordered(pols):
            s = pols[name]["summary"]
            rows.append(_row(label, name, s))
            fails = s.get("failures", {})
            fail_rows.append(
                [label, POLICY_LABEL.get(name, name), ci(s)]
                + [str(fails.get(m, "—")) for m in FAILURE_LABEL]
            )
            sides = s.get("success_by_side", {})
            side_rows.append(
                [label, POLICY_LABEL.get(name, name)]
                + [
                    f"{sides[k]['successes']}/{sides[k]['n']} ({pct(sides[k]['rate'])})"
                    if k in sides and sides[k]["n"]
                    else "—"
                    for k in ("+x", "-x", "+y", "-y")
                ]
            )
        for pair, c in (ev.get("pairs") or {}).items():
            mc, d = c["mcnemar"], c["final_distance_diff_m"]
            a, b = pair.split(" vs ")
            pair_rows.append(
                [label, f"{POLICY_LABEL.get(a, a)} vs {POLICY_LABEL.get(b, b)}",
                 str(mc["a_only"]), str(mc["b_only"]), f"{mc['p']:.3g}",
                 f"{1e3 * d['mean']:+.1f} [{1e3 * d['lo']:+.1f}, {1e3 * d['hi']:+.1f}]"]
            )  # fmt: skip
        said = [v for b in ("optimized", "memory+dagger") if (v := verdict(ev, "pre-trained", b))]
        trained = [n for n in pols if n not in TEACHERS]  # teacher-only evals compare nothing
        if trained and not said:
            said = ["the comparison needs the pre-trained and another trained policy"]
        for v in said:
            notes.append(f"{label[0].upper() + label[1:]}: {v}.")
    if not rows:
        return blocks + [Para(n) for n in notes]
    header = ["condition", "policy", "scans", "success [95 % CI]", "overshoot",
              "median final distance (mm)", "median final angle (°)", "mean final distance (mm)",
              "steps to target", "peak force (N)", "final q"]  # fmt: skip
    blocks.append(Table(header, rows))
    first = next(ev for ev in evals.values() if ev is not None)
    c = first.get("config", {})
    blocks.append(
        Para(
            f"Held-out scans: phantoms from seed {c.get('phantom_seed_start', 1000)} on "
            f"(explicit seeds: {c.get('phantom_seeds') or 'none'}), "
            f"{c.get('starts_per_phantom', 1)} start pose(s) each (start-pose seed "
            f"{c.get('start_seed')}), at most {c.get('max_steps')} control steps at 2 Hz; "
            "every policy scans the same scans. Starts beyond training: 3-5 cm and 5-10° from "
            "the standard plane (training: 1-3 cm, 1-5°); the hand's 10 Hz loop scans the same "
            "30 s at 10 Hz. Success: an acceptable plane reached and held to the end of the "
            "scan (breathing: as the breathing section defines it), with its 95 % Wilson "
            "interval; overshoot: q rose "
            "above 0.8 and later fell below 0.2; steps to target: first step of the final held "
            "run of acceptable states (mean over successful scans); final distance/angle: "
            "ground-truth error to the standard plane at the end; peak force: largest true "
            "normal force of all scans. The sonographer row is the ideal hand (it sees the "
            "ground truth) through the same 2 Hz control loop: what the control rate costs."
        )
    )
    blocks += [Para(n) for n in notes]
    if pair_rows:
        blocks.append(Heading(3, "Paired comparisons (same scans)"))
        blocks.append(
            Table(
                [
                    "condition",
                    "pair (A vs B)",
                    "only A succeeded",
                    "only B succeeded",
                    "McNemar exact p",
                    "final distance A − B (mm) [95 % CI]",
                ],
                pair_rows,
            )  # fmt: skip
        )
    blocks.append(Heading(3, "Why scans fail"))
    blocks.append(Table(["condition", "policy", "success", *FAILURE_LABEL.values()], fail_rows))
    blocks.append(
        Para(
            "Each failed scan is counted once, under the first that applies: lost contact "
            "(force below 1 N or under half the face in contact); found it, passed it (an "
            "acceptable plane was reached and left); drifted off (ended > 2 mm further from the "
            "plane than it started); oscillated (3 or more reversals of the distance, each "
            ">= 1 mm); never found it (the kidney's section never reached half its "
            "standard-plane area); stopped short (the rest: closer, but not there)."
        )
    )
    blocks.append(Heading(3, "Success by where the plane lay at the start"))
    blocks.append(
        Table(
            [
                "condition",
                "policy",
                "along the array +x",
                "along −x",
                "across the plane +y",
                "across −y",
            ],
            side_rows,
        )  # fmt: skip
    )
    blocks.append(
        Para(
            "Where the standard position lay in the probe frame at the start: along the array "
            "(probe x: in the image, the kidney off-centre) or across the image plane (probe y: "
            "out of the image, which one frame cannot tell apart by side)."
        )
    )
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
        with_video = ev.get("config", {}).get("video_scans")
        eps = ev["policies"][policy]["episodes"]
        for i, e in enumerate(eps if with_video is None else eps[:with_video]):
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
        blocks += _strip_blocks(run, out, "optimized", tag, i, e, "optimized_target", what)
    else:
        blocks.append(
            Para(
                "No post-optimized scan that stops at the target among those recorded on "
                f"video (the first {_video_scans(evals)} of each evaluation): none reached an "
                "acceptable plane and held it to the end without overshooting."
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
    ours = pick_episode(evals, "memory+dagger", "target")
    if ours is not None:
        tag, i, e = ours
        what = "memory + DAgger scan (ours) that stops at the target"
        blocks += _strip_blocks(run, out, "memory+dagger", tag, i, e, "memory_dagger_target", what)
    return blocks


def _video_scans(evals: dict[str, dict[str, Any] | None]) -> str:
    """How many scans per evaluation were recorded on video ("?" where no config says)."""
    counts = {ev.get("config", {}).get("video_scans") for ev in evals.values() if ev is not None}
    counts.discard(None)
    return str(counts.pop()) if len(counts) == 1 else "?"


def start_distance_section(
    run: Path, out: Path, evals: dict[str, dict[str, Any] | None]
) -> list[Block]:
    """Success against the start's distance, over the breathing-off evaluations (training
    range and beyond), as a figure."""
    from us_train import plots

    scans: dict[str, list[tuple[float, bool]]] = {}
    for tag in ("off", "far"):
        ev = evals.get(tag)
        for name, r in (ev or {}).get("policies", {}).items():
            scans.setdefault(POLICY_LABEL.get(name, name), []).extend(
                (float(e["start_distance_m"]), bool(e["success"]))
                for e in r["episodes"]
                if "start_distance_m" in e
            )
    if not scans:
        return []
    plots.plot_success_vs_start(out / "success_vs_start_distance.png", scans)
    return [
        Heading(2, "Success against start distance"),
        Image(
            "success_vs_start_distance.png",
            "success rate (95 % Wilson interval) by start distance, breathing off; "
            "the training starts are 1-3 cm",
        ),
    ]


def confidence_section(run: Path, out: Path, tags: list[str]) -> list[Block]:
    """Confidence-over-time plots eval writes, breathing off and on (and, where the run has
    it, the 10 Hz breathing policy's through the breaths)."""
    blocks: list[Block] = [Heading(2, "Confidence over time, pre-trained vs optimized")]
    for tag in tags:
        directory, label = EVALS[tag]
        src = run / directory / "confidence.png"
        name = f"confidence_breathing_{tag}.png"
        if src.exists():
            shutil.copyfile(src, out / name)
            blocks.append(Image(name, f"q(s) over held-out scans, {label}"))
        else:
            blocks.append(Para(f"{label[0].upper() + label[1:]}: not available."))
    return blocks


def yes_no(v: Any) -> str:
    """yes / no / — of an optional flag."""
    return "—" if v is None else ("yes" if v else "no")


def rust_section(run: Path) -> list[Block]:
    """The exported policy in the Rust loop against its Python evaluation on the same scans."""
    blocks: list[Block] = [Heading(2, "Rust closed loop = Python evaluation (same scans)")]
    res = _read_json(run / "rust_eval" / "rust_eval.json")
    if res is None:
        return blocks + [Para("Not available: the step did not run.")]
    if not res.get("available"):
        return blocks + [Para(f"Not available: {res.get('reason', 'no summary was written')}")]
    name = res.get("policy", "")
    rows = [
        [loop, str(s.get("episodes")), ci(s), pct(s.get("overshoot_rate")),
         num(s.get("median_final_distance_m"), ".1f", 1e3),
         num(s.get("median_final_angle_rad"), ".1f", 180.0 / np.pi),
         num(s.get("max_peak_force_n"), ".1f")]
        for loop, s in (("Python (torch, us_py.VecEnv)", res["python"]),
                        ("Rust (us-runtime: iceoryx2 nodes, tract)", res["rust"]))
    ]  # fmt: skip
    header = ["loop", "scans", "success [95 % CI]", "overshoot", "median final distance (mm)",
              "median final angle (°)", "peak force (N)"]  # fmt: skip
    blocks.append(Table(header, rows))
    ag, mc = res["agreement"], res["pair"]["mcnemar"]
    gate = res.get("gate", {})
    blocks.append(
        Para(
            f"The {POLICY_LABEL.get(name, name)} policy, exported to ONNX, on the first "
            f"{ag['scans']} scans of the breathing-off evaluation. The Rust loop ran in lockstep "
            "(`policy.lockstep`: the controller waits for every action, so the run does not "
            "depend on the machine) to the episode limit, as Python's scans do. Same outcome "
            f"on {ag['same_success']} of {ag['scans']} scans (same failure mode on "
            f"{ag['same_failure']}); McNemar between the loops {mc['a_only']} / {mc['b_only']}, "
            f"p = {mc['p']:.3g}. Largest per-step action difference "
            f"{ag['max_action_diff_normalised']:.2g} in normalised units (the first actions, "
            "from the same reset, differ only by torch vs tract arithmetic; after that the "
            "8-bit image and the contact amplify state differences of ~1e-10 m)."
            f"{_replay_sentence(res.get('replay'))}{_latency_sentence(res.get('loop_latency'))}"
            " Gate: "
            f"{gate.get('fresh', '—')} fresh actions, {gate.get('deadline_misses', '—')} "
            f"deadline misses, {gate.get('rejected_non_finite', '—')} rejected. Metrics on "
            "both sides: `us_sim::metrics` (Python through `us_py.scan_metrics`), read from "
            "the runtime's summary JSON (`us-runtime --summary`)."
        )
    )
    return blocks


def _replay_sentence(replay: dict[str, Any] | None) -> str:
    """The teacher-forced parity in words (empty when the run has none)."""
    if not replay:
        return ""
    return (
        f" Teacher-forced (Python's env stepped with the Rust loop's own commands, torch "
        f"acting on every state it reaches): {replay['steps']} steps of {replay['scans']} "
        f"scans, states equal to {replay['max_state_diff_m']:.1g} m, torch's action within "
        f"{replay['max_action_diff_normalised']:.2g} (normalised) of tract's at every step."
    )


def _latency_sentence(latency: dict[str, Any] | None) -> str:
    """The loop latency in words (empty when not measured)."""
    if not latency or not latency.get("count"):
        return ""
    return (
        f" Loop latency (observation published → command at the sim; lockstep, so not the "
        f"deployment figure of `make bench`): p50 {latency['p50_s'] * 1e3:.1f} ms, p99 "
        f"{latency['p99_s'] * 1e3:.1f} ms, max {latency['max_s'] * 1e3:.1f} ms over "
        f"{latency['count']} periods, also in the session's MCAP (`/us/loop_latency`)."
    )


def experiments_section(out: Path, figures: Path = FIGURES) -> list[Block]:
    """Where the gap comes from: the oracle row and the learning curve, measured by the
    experiment scripts on the same held-out scans (not by this run: they cost more training
    than the demo's time allows)."""
    blocks: list[Block] = [Heading(2, "Where the gap comes from (experiment scripts)")]
    oracle = _read_json(figures / "oracle_row.json")
    curve = _read_json(figures / "learning_curve_bc.json")
    if oracle is None and curve is None:
        return blocks + [Para(f"Not available: no experiment results in {figures}.")]
    if oracle is not None:
        rows = [["ground-truth offset as an input (oracle)", str(oracle["scans"]), ci(oracle),
                 pct(oracle.get("overshoot_rate")),
                 num(oracle.get("median_final_distance_m"), ".1f", 1e3),
                 num(oracle.get("mean_steps_to_target"), ".1f")]]  # fmt: skip
        header = ["policy", "scans", "success [95 % CI]", "overshoot",
                  "median final distance (mm)", "mean steps to target"]  # fmt: skip
        blocks.append(Table(header, rows))
        blocks.append(
            Para(
                "The reference's single-frame network, trained on the same kind of "
                "demonstrations with the standard position in the probe frame as an extra "
                f"input, on {oracle['scans']} held-out scans (phantoms from "
                f"{oracle.get('phantom_seed_start')}, start seed {oracle.get('start_seed')}: "
                f"this report's breathing-off scans), by `{oracle['source']}`. Told where the "
                "plane is, the network's control and the 2 Hz loop lose nothing measurable: "
                "the gap to the sonographer is perception."
            )
        )
    if curve is not None:
        png = figures / "learning_curve_bc.png"
        if png.exists():
            shutil.copyfile(png, out / "experiment_learning_curve.png")
            blocks.append(
                Image(
                    "experiment_learning_curve.png",
                    "behaviour cloning: held-out success against the number of demonstrations",
                )  # fmt: skip
            )
        points = ", ".join(
            f"{r['demos']} demonstrations {pct(r['success_rate'])} "
            f"[{100 * r['success_ci95'][0]:.0f}-{100 * r['success_ci95'][1]:.0f}]"
            for r in curve
        )
        blocks.append(
            Para(
                f"Learning curve of behaviour cloning (single frame, {curve[0]['scans']} "
                f"held-out scans each, `bench/experiments/learning_curve.sh`): {points}."
            )
        )
    return blocks


#: The peer table's rows that run our own network (exported, they run in tract).
OUR_NETWORK_ROWS = ("pre-trained", "optimized", "dagger")


def _inference_cell(row: dict[str, Any], tract: dict[str, Any] | None) -> str:
    """A peer row's inference time per control step: its own torch measurement (and a chunking
    policy's planning call), or for our network's rows the tract figure of ``make bench``."""
    t = row.get("inference_ms")
    if t:
        plan = t.get("plan_ms")
        return f"{t['median']:.1f}" + ("" if plan is None else f" (planning {plan:.0f})")
    if tract and row["policy"].startswith(OUR_NETWORK_ROWS):
        return f"{tract['median']:.2f} (tract)"
    return "—"


def peers_section(figures: Path = FIGURES) -> list[Block]:
    """The peer benchmark (issue #17): LeRobot's ACT and Diffusion Policy and textbook DAgger
    beside the reference's rows on the same held-out scans, measured by
    ``bench/experiments/peers.sh`` (and ``peers_diffusion.sh``)."""
    blocks: list[Block] = [Heading(2, "Peers on the same benchmark (experiment script)")]
    peers = _read_json(figures / "peers.json")
    if peers is None:
        return blocks + [Para(f"Not available: no peer results in {figures}.")]
    tract = peers.get("tract_ms")
    rows = []
    for r in peers["rows"]:
        mc = r.get("vs_pre_trained")
        test = "—" if mc is None else f"{mc['a_only']} / {mc['b_only']}, p = {mc['p']:.2g}"
        if r.get("paired_pre_trained"):
            test += f" (against a behaviour-cloned {pct(r['paired_pre_trained']['success_rate'])})"
        train = r.get("train_wall_s")
        rows.append(
            [r["policy"], str(r["scans"]), ci(r), pct(r.get("overshoot_rate")),
             num(r.get("median_final_distance_m"), ".1f", 1e3),
             num(r.get("median_final_angle_rad"), ".1f", 180 / np.pi),
             "—" if train is None else f"{train:.0f}", _inference_cell(r, tract), test]
        )  # fmt: skip
    header = ["policy", "scans", "success [95 % CI]", "overshoot", "median final distance (mm)",
              "median final angle (deg)", "training wall time (s)", "inference per step (ms)",
              "McNemar vs pre-trained (pre-trained only / it only)"]  # fmt: skip
    blocks.append(Table(header, rows))
    blocks.append(
        Para(
            f"All on the same held-out scans (phantoms from {peers.get('phantom_seed_start')}, "
            f"start seed {peers.get('start_seed')}: this report's breathing-off scans), trained "
            "on the same 300 demonstrations, by `" + peers["source"] + "` (not by this run). "
            "ACT and Diffusion Policy are LeRobot's, trained from scratch by `lerobot-train` on "
            "our LeRobot export at 64 x 64 (no pretrained backbone can be downloaded here); the "
            "DAgger row is textbook DAgger with the ground-truth sonographer as expert, our "
            "network, as many expert queries as the post-optimization. Wall times are on this "
            "2-core CPU. Inference per control step: the median of every call in the closed loop "
            "(batch 1, one thread; `bench/experiments/peer_inference.py`), for a chunking "
            "policy also its planning calls; our network's rows run the exported graph in "
            "tract (`make bench`). A row paired against another run's behaviour cloning says "
            "so."
        )
    )
    return blocks


def _tracking_figure(evals: dict[str, dict[str, Any] | None], out: Path) -> list[Block]:
    """The distance from the moving plane over time through the breaths, both protocols."""
    from us_train import plots

    protocols = (
        ("free breathing", ("on", "hand_on", "on_10hz")),
        ("breath hold", ("hold", "hand_hold", "hold_10hz")),
    )
    panels: dict[str, dict[str, tuple[float, list[Any]]]] = {}
    for title, tags in protocols:
        for tag in tags:
            ev = evals.get(tag)
            if ev is None:
                continue
            hz = float(_sim_table(ev, "sim").get("control_rate_hz", 2.0))
            for name in _ordered(ev["policies"]):
                label = f"{POLICY_LABEL.get(name, name)} ({hz:g} Hz)"
                traces = [e["distance_trace"] for e in ev["policies"][name]["episodes"]]
                panels.setdefault(title, {})[label] = (1.0 / hz, traces)
    if not panels:
        return []
    plots.plot_tracking(out / "breathing_tracking.png", panels)
    alt = (
        "distance from the moving standard plane over time (median and quartiles over the "
        "scans; dotted: the 5 mm of an acceptable plane)"
    )
    return [Image("breathing_tracking.png", alt)]


def breathing_section(
    evals: dict[str, dict[str, Any] | None], out: Path, memory_scale: float | None = None
) -> list[Block]:
    """The breathing patient: each protocol's success definition and, per policy, success
    and how closely the probe followed the moving plane (a figure over time, into ``out``);
    ``memory_scale``: the memory policy's ``execution_scale`` (None: no such policy)."""
    blocks: list[Block] = [Heading(2, "A breathing patient (free breathing and breath hold)")]
    rows = []
    band, settle = 1.0, 1.0  # us_train.train.eval.FORCE_BAND_N / FORCE_SETTLE_S, as it wrote them
    for tag in BREATHING_EVALS:
        ev = evals.get(tag)
        if ev is None:
            continue
        for name in _ordered(ev["policies"]):
            s = ev["policies"][name]["summary"]
            band, settle = s.get("force_band_n", band), s.get("force_settle_s", settle)
            rows.append(
                [EVALS[tag][1], POLICY_LABEL.get(name, name), str(s.get("episodes")), ci(s),
                 num(s.get("median_tracking_rms_m"), ".1f", 1e3),
                 num(s.get("median_final_distance_m"), ".1f", 1e3),
                 f"{num(s.get('median_max_force_error_n'), '.2f')} / "
                 f"{num(s.get('max_force_error_n'), '.2f')}",
                 pct(s.get("force_in_band_share"))]
            )  # fmt: skip
    if not rows:
        return blocks + [Para("Not available: no breathing evaluation ran.")]
    header = ["condition", "policy", "scans", "success [95 % CI]",
              "median tracking RMS (mm)", "median final distance (mm)",
              "force error, median / worst scan (N)",
              f"periods within ±{band:g} N"]  # fmt: skip
    blocks.append(Table(header, rows))
    blocks += _tracking_figure(evals, out)
    phantom = _sim_table(evals.get("on") or evals.get("hand_on"), "phantom")
    a_m = float(phantom.get("breathing_amplitude_m", 0.0))
    period = float(phantom.get("breathing_period_s", 4.0))
    hold = _sim_table(evals.get("hold") or evals.get("hand_hold"), "phantom")
    peak = 2 * np.pi * a_m / period
    blocks.append(
        Para(
            f"The kidney moves ±{1e3 * a_m:.0f} mm cranio-caudally with a {period:g} s breath "
            f"(peak speed {1e3 * peak:.1f} mm/s). Free breathing: a scan succeeds when at "
            "least 80 % of its last breath shows an acceptable plane (a sonographer records a "
            "cine loop of about one breath and keeps its good frames); tracking RMS is the "
            "distance from the moving plane over that breath. Breath-hold protocol: the "
            f"patient holds at end-expiration for {float(hold.get('breath_hold_s', 12.0)):g} s, "
            f"breathes {int(hold.get('breaths_between_holds', 2))} times, holds again; a scan "
            "succeeds when an acceptable plane is held for 1 s inside a hold (tracking RMS over "
            "the held steps). One definition, `us_sim::metrics`, for Rust and Python. The "
            "hand's 10 Hz loop is the sonographer as it records demonstrations (0.2 s "
            "reaction lag, extrapolating the plane's motion, up to twice its hand speed); the "
            "policy's 10 Hz loop rows, where present, are the breathing policy of `make demo "
            "BREATHING=1` (three 1 s memory policies trained in that loop, executing the mean "
            "of their actions times a gain chosen on other held-out phantoms, "
            "`bench/experiments/breathing_demo.sh`); "
            "the other rows run the policies' 2 Hz loop, where an action is a per-image motion "
            "(the sonographer's: 0.8 mm) executed over 0.5 s, about 1.6 mm/s"
            + (
                f" ({1.6 * memory_scale:.1f} mm/s for the memory policy, which executes "
                f"{memory_scale:g} samples' worth per action)"
                if memory_scale and memory_scale != 1.0
                else ""
            )
            + ": far below the breath's peak, so no policy of the reference's design follows "
            "free breathing in that loop, and the breath hold is the protocol it can use there. "
            "Contact under motion: the force error is the largest difference between the true "
            "normal force on any servo tick and the force setpoint, from "
            f"{settle:g} s into the scan on (the probe is set on the skin at a lighter "
            "press, which the force loop brings to the setpoint within about a second), for "
            f"the median scan and the worst; issue #16's target is ±{band:g} N."
        )
    )
    return blocks


def _sim_table(ev: dict[str, Any] | None, table: str) -> dict[str, Any]:
    """A table (``phantom``, ``sim``) of an evaluation's sim config ({} when unknown)."""
    path = ((ev or {}).get("config") or {}).get("sim_config")
    if not path or not Path(path).exists():
        return {}
    from us_train import common

    return common.tomllib.loads(Path(path).read_text()).get(table, {})


def timing_section(run: Path, timings: dict[str, Any] | None) -> list[Block]:
    """Wall time of every stage and the exact commands."""
    blocks: list[Block] = [Heading(2, "Wall time and how to reproduce")]
    if not timings:
        return blocks + [Para("Not available: timings.json is missing.")]
    stages = timings.get("stages", {})
    rows = [[k, f"{v:.1f}"] for k, v in stages.items()]
    if "total_s" in timings:  # the run's own account, which knows what ran side by side
        total = float(timings["total_s"]) + float(stages.get("report", 0.0))
    else:
        total = sum(float(v) for v in stages.values())
    rows.append(["**whole demo** (record → report)", f"**{total:.1f}**"])
    blocks.append(Table(["stage", "wall time (s)"], rows))
    note = "Measured on the machine that ran it; `make setup` (build) not included."
    jobs = int(timings.get("jobs", 1))
    if jobs > 1:
        note += (
            f" {jobs} jobs: the recordings ran side by side, bc → quality → post_opt → "
            "eval_reference (the reference's policies' and the teachers' evaluations, on a second "
            "core once dagger was done) beside memory_bc → dagger, and eval (the memory "
            f"policy's evaluations {jobs} at a time, the others' results reused) beside "
            "rust_eval, so stage times overlap; the whole demo counts each step's slowest lane."
        )
    blocks.append(Para(note))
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
    evals = {tag: _read_json(run / d / "eval.json") for tag, (d, _) in EVALS.items()}
    for tag in OPTIONAL_EVALS:  # only runs with the stage that writes them have them
        if evals[tag] is None:
            del evals[tag]
    shown = {tag: evals[tag] for tag in ("off", "on")}  # the breathing evals with plots/videos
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
    blocks += dagger_section(run, out)
    blocks += comparison_section(evals)
    memory = _read_json(run / "dagger" / "final" / "config.json")
    scale = float(memory["model"].get("execution_scale", 1.0)) if memory else None
    blocks += breathing_section(evals, out, scale)
    blocks += experiments_section(out)
    blocks += peers_section()
    blocks += start_distance_section(run, out, evals)
    blocks += confidence_section(run, out, [*shown, *(t for t in ("on_10hz",) if t in evals)])
    blocks += strips_section(run, out, shown)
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
