"""The oracle against the real Acronym mug's FleX labels (`acbins check-labels`)."""

from __future__ import annotations

from benchmarks.bench_oracle import SAMPLE


def run() -> list[str]:
    from acbins.grasps.check import check_source

    head = ["## Oracle vs FleX labels (real Acronym mug)", ""]
    if not (SAMPLE / "grasps").is_dir():
        return [*head, f"(skipped: the sample is absent at {SAMPLE})", ""]
    lines = [
        *head,
        "`acbins check-labels ../shared/fixtures/acronym --friction MU`. The oracle is not tuned",
        "to this file; friction 1.0 (the default) is the value Acronym's FleX simulation used.",
        "",
        "| friction | tp | fp | fn | tn | accuracy | precision | recall |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for mu in (1.0, 0.5):
        c = check_source(SAMPLE, friction=mu).agreement.overall
        lines.append(
            f"| {mu:g} | {c.tp} | {c.fp} | {c.fn} | {c.tn} | {c.accuracy:.3f} | "
            f"{c.precision:.3f} | {c.recall:.3f} |"
        )
    c1 = check_source(SAMPLE).agreement.overall
    lines += [
        "",
        f"Always answering \"success\" scores {c1.reference_positive_rate:.3f} accuracy on this "
        "file: the oracle is above it, but far from FleX. Where they disagree (see the oracle's "
        "docstring): FleX keeps most thin-wall grasps whatever the contact angle, and drops "
        "grasps across the body beyond about 10 degrees; one friction cone models neither.",
        "",
    ]
    return lines
