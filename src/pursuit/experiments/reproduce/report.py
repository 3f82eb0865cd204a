"""``report.md`` and ``report.html``: our numbers beside the paper's, the claims, the figures."""

from __future__ import annotations

import base64
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ...protocol.evaluation import PAPER
from .beyond import beyond_claims, write_beyond_report
from .body import body_claims, write_body_report
from .claims import claims
from .plan import Preset, plan


@dataclass
class Report:
    """Blocks rendered both as Markdown and as HTML with the figures inline."""

    blocks: list = field(default_factory=list)

    def h(self, level: int, text: str):
        self.blocks.append(("h", level, text))

    def p(self, text: str):
        self.blocks.append(("p", text))

    def table(self, header: list, rows: list):
        self.blocks.append(("table", header, rows))

    def figure(self, png: Path, caption: str):
        self.blocks.append(("img", png, caption))

    def markdown(self, root: Path) -> str:
        lines = []
        for b in self.blocks:
            if b[0] == "h":
                lines += ["#" * b[1] + " " + b[2], ""]
            elif b[0] == "p":
                lines += [b[1], ""]
            elif b[0] == "table":
                lines += ["| " + " | ".join(b[1]) + " |", "|" + "---|" * len(b[1])]
                lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in b[2]] + [""]
            else:
                lines += [f"![{b[2]}]({b[1].relative_to(root)})", "", f"*{b[2]}*", ""]
        return "\n".join(lines)

    def html(self) -> str:
        from html import escape

        body = []
        for b in self.blocks:
            if b[0] == "h":
                body.append(f"<h{b[1]}>{escape(b[2])}</h{b[1]}>")
            elif b[0] == "p":
                body.append(f"<p>{escape(b[1])}</p>")
            elif b[0] == "table":
                head = "".join(f"<th>{escape(str(c))}</th>" for c in b[1])
                rows = "".join("<tr>" + "".join(f"<td>{escape(str(c))}</td>" for c in row) + "</tr>" for row in b[2])
                body.append(f"<table><tr>{head}</tr>{rows}</table>")
            else:
                data = base64.b64encode(b[1].read_bytes()).decode()
                body.append(f'<figure><img src="data:image/png;base64,{data}" alt="{escape(b[2])}">'
                            f"<figcaption>{escape(b[2])}</figcaption></figure>")
        style = ("body{font-family:sans-serif;max-width:70em;margin:2em auto;line-height:1.4}"
                 "table{border-collapse:collapse}td,th{border:1px solid #bbb;padding:.2em .5em}"
                 "img{max-width:100%}figcaption{font-style:italic}")
        return (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>pursuit reproduce</title>"
                f"<style>{style}</style></head><body>{''.join(body)}</body></html>")


def _f2(x: float) -> str:
    return f"{x:.2f}"


def write_report(out: Path, preset: Preset, r: dict, figs: dict, state: dict) -> Path:
    from ...store import provenance
    from ...version import __version__

    rep = Report()
    body = preset.kind == "body"
    titles = {"body": "Self-calibration on the body", "beyond": "Beyond the paper",
              "paper": "Teulière et al. 2015, reproduced"}
    rep.h(1, f"{titles[preset.kind]}: preset '{preset.name}'")
    lengths = (f"Training {preset.iterations:,} iterations" if preset.kind == "beyond" else
               f"Nominal training {preset.iterations:,} iterations, perturbed runs to {preset.perturbed_iterations:,}")
    rep.p(f"Preset '{preset.name}': {preset.description}. {lengths}, {preset.trials} trials (seeds "
          f"{', '.join(str(s) for s in range(preset.trials))}), {preset.sequences} test sequences. "
          f"Wall time {state['wall_s'] / 60:.1f} min in all ({state['invocations']} invocation(s)) on "
          f"{os.cpu_count()} CPU(s) ({provenance.environment()['cpu']['model']}); pursuit {__version__}, "
          f"written {time.strftime('%Y-%m-%d %H:%M')}. Each run's environment.json names the machine and "
          f"package versions it was trained with.")
    own = preset.kind != "paper"        # claims of this project, not the paper's
    cl = {"body": lambda: body_claims(r["body"], preset), "beyond": lambda: beyond_claims(r["beyond"], preset),
          "paper": lambda: claims(r, preset)}[preset.kind]()
    rep.h(2, f"Claims: {sum(c.reproduced for c in cl)} of {len(cl)} " + ("hold" if own else "reproduced"))
    rep.table(["claim", "rule", "found", "holds" if own else "reproduced"],
              [[c.text, c.rule, c.found, "yes" if c.reproduced else "**no**"] for c in cl])
    if body:
        write_body_report(rep, r["body"], preset, figs)
    elif preset.kind == "beyond":
        write_beyond_report(rep, r["beyond"], preset, figs)
    else:
        _paper_sections(rep, r, figs)
    _runs(rep, preset, state)
    (out / "report.md").write_text(rep.markdown(out))
    (out / "report.html").write_text(rep.html())
    return out / "report.md"


def _paper_sections(rep: Report, r: dict, figs: dict) -> None:

    f5 = r["fig5"]
    rep.h(2, "Fig. 5: test errors, initial and trained")
    rows = [["initial (seed 0)", *(_f2(f5["initial"][k]) for k in ("mae_pan", "sd_pan", "mae_tilt", "sd_tilt"))]]
    rows += [[f"trained, seed {s}", *(_f2(t[k]) for k in ("mae_pan", "sd_pan", "mae_tilt", "sd_tilt"))]
             for s, t in enumerate(f5["trials"])]
    rows += [["paper", *(_f2(PAPER[k]) for k in ("mae_pan", "sd_pan", "mae_tilt", "sd_tilt"))]]
    rep.table(["model", "MAE pan", "SD pan", "MAE tilt", "SD tilt"], rows)
    rep.p("Per held-out photograph (seed 0), pan/tilt MAE: " + "; ".join(
        f"{n} {v['mae_pan']:.2f}/{v['mae_tilt']:.2f}" for n, v in f5["per_texture"].items()) + " deg/s. "
        "The low-texture probe (rocket: a plain night sky and one thin rocket, outside the paper's "
        "premise of textured objects; not in the test set), same protocol, per trial: " + ", ".join(
        f"{t['mae_pan']:.2f}/{t['mae_tilt']:.2f}" for t in f5["low_texture"]) + " deg/s.")
    rep.figure(figs["fig5"], "Fig. 5: distribution of the test velocity errors, initial and trained model (seed 0).")

    rep.h(2, "Fig. 6: two constant-velocity test sequences")
    rep.p("; ".join(f"{c['texture']}: object pan {c['object'][0][0]:+.0f} deg/s, eye pan "
                    f"{c['eye'][-1][0]:+.0f} deg/s at the end" for c in r["fig6"]) + ".")
    rep.figure(figs["fig6"], "Fig. 6: frames k-1 (red) and k (cyan) at the start and the end of a period of "
               "constant object velocity; object (red dots) and eye (blue crosses) pan velocity.")

    rep.h(2, "Fig. 7: error against object speed")
    rep.p("The paper sees the error grow from about 20 deg/s: 2 deg of shift between frames 100 ms apart, "
          "more than the 1.8 deg a fine-scale patch covers. Mind that 20 iterations at a constant 12.5 deg/s "
          "or more carry the eye past its 25 deg reset. After it the eye looks at another part of the plane "
          "than its centre, where the velocity that holds the image still is not the object's angular "
          "velocity the error compares with: an eye that stabilises the image perfectly (no perception, no "
          "delay; the row below) errs there too. So this curve measures the resets and the geometry as well "
          "as pursuit (docs/beyond.md measures it also with each sequence started clear of the resets).")
    rep.table(["speed (deg/s)", *(f"{q['speed']:g}" for q in r["fig7"])],
              [["pan MAE", *(_f2(q["mae"]) for q in r["fig7"])], ["SD", *(_f2(q["sd"]) for q in r["fig7"])]]
              + ([["a perfect stabiliser", *(_f2(q["floor"]) for q in r["fig7"])]] if "floor" in r["fig7"][0] else []))
    rep.figure(figs["fig7"], "Fig. 7: pan MAE of constant-velocity test sequences against the object speed; "
               "error bars one SD; grey: a perfect stabiliser.")

    rep.h(2, "Fig. 8: one or two scales")
    by_k = {m: {q["iteration"]: q["mae_pan"] for q in rows} for m, rows in r["fig8"].items()}
    ks = sorted(set().union(*by_k.values()))
    rep.table(["iteration", *(m.replace("_", "-") for m in r["fig8"])],
              [[f"{k:,}", *(_f2(by_k[m][k]) if k in by_k[m] else "" for m in r["fig8"])] for k in ks])
    rep.figure(figs["fig8"], "Fig. 8: pan test MAE along training; error bars half the SD over sequences.")

    rep.h(2, "Fig. 9: weights of each action over the coarse and the fine features")
    d = r["fig9"]["pan"]
    rep.table(["pan action", *(f"{a:g}" for a in d["actions"])],
              [[scale, *(_f2(x) for x in np.mean([t[scale] for t in d["trials"]], 0))] for scale in ("coarse", "fine")])
    rep.figure(figs["fig9"], "Fig. 9: norm of each pan action's weight vector over the coarse and the fine "
               "features, mean over trials.")

    rep.h(2, "Fig. 10: perturbations")
    rep.table(["rotation", "before", "peak after", "end", "test after (pan/tilt)"],
              [[f"{a} deg", _f2(np.mean(c["pre"])), _f2(np.mean(c["peak"])), _f2(np.mean(c["final"])),
                ", ".join(f"{t['mae_pan']:.2f}/{t['mae_tilt']:.2f}" for t in c["tests"])]
               for a, c in r["fig10"].items()])
    rep.figure(figs["fig10"], "Fig. 10: pan training MAE (windows of 1000 measurements) with the input images "
               "rotated from the end of the nominal training on; mean and SD over trials.")

    rep.h(2, "Fig. 11: orientations of the bases that drive pan")
    sh = r["fig11"]["shifts"]
    rep.p("Shift of the pan weight distribution against the nominal model: " + "; ".join(
        f"{a} deg rotation: weights {s['weights']:+.0f} deg, density of bases {s['density']:+.0f} deg"
        for a, s in sh.items()) + ". Mean fraction of each basis explained by its Gabor fit: " + ", ".join(
        f"{n} {np.mean(m['explained']):.2f}" for n, m in r["fig11"]["models"].items()) + ".")
    rep.figure(figs["fig11"], "Fig. 11: pan weight norm of each basis (circles: green coarse, blue fine) "
               "against its Gabor orientation; red: mean over 30 deg bins; grey: density of bases.")


def _runs(rep: Report, preset: Preset, state: dict) -> None:
    rep.h(2, "Runs")
    rows = []
    for spec in plan(preset):
        secs = state["training_s"].get(spec.name)
        rows.append([spec.name, f"{spec.iterations:,}", spec.parent or "", " ".join(spec.overrides),
                     f"{secs:.0f}" if secs is not None else "(earlier)"])
    rep.table(["run", "iterations", "branched from", "settings", "training s"], rows)
