"""A report table, written as markdown (docs) and as LaTeX (the paper's format)."""

from __future__ import annotations

from dataclasses import dataclass, field

_LATEX_ESCAPES = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\textasciicircum{}",
}


def latex_escape(text: str) -> str:
    return "".join(_LATEX_ESCAPES.get(ch, ch) for ch in text)


def fmt(value: float | None, spec: str = ".4f") -> str:
    return "–" if value is None else format(value, spec)


@dataclass
class Table:
    title: str
    columns: list[str]
    rows: list[list[str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def markdown(self) -> str:
        lines = [f"### {self.title}", ""]
        lines += [f"> {note}" for note in self.notes]
        if self.notes:
            lines.append("")
        lines.append("| " + " | ".join(self.columns) + " |")
        lines.append("|" + "|".join(" --- " for _ in self.columns) + "|")
        lines += ["| " + " | ".join(row) + " |" for row in self.rows]
        if not self.rows:
            lines.append(
                "| " + " | ".join(["(no runs found)"] + [""] * (len(self.columns) - 1)) + " |"
            )
        return "\n".join(lines) + "\n"

    def latex(self) -> str:
        spec = "l" + "r" * (len(self.columns) - 1)
        body = [" & ".join(latex_escape(c) for c in row) + r" \\" for row in self.rows]
        return "\n".join(
            [
                r"\begin{table}[h]",
                r"\centering",
                rf"\caption{{{latex_escape(self.title)}}}",
                rf"\begin{{tabular}}{{{spec}}}",
                r"\hline",
                " & ".join(latex_escape(c) for c in self.columns) + r" \\",
                r"\hline",
                *body,
                r"\hline",
                r"\end{tabular}",
                r"\end{table}",
                "",
            ]
        )
