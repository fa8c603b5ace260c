"""Incremental teaching sessions: show an object, label it, demonstrate a grasp, ask, and watch the
posteriors move, one command at a time (interactively or from a script file).

A session reads one command a line; ``#`` starts a comment. Commands::

    observe <name> <file>                     a cloud file (.ply .pcd .xyz .npz)
    observe <name> box <x> <y> <z>            a simulated Kinect view of a primitive (m)
    observe <name> cylinder r=<radius> h=<height>
    label <object> <task> yes|no              a positive or negative example (no grasp)
    demonstrate <object> <task> <fraction>    a positive example grasped at that fraction
    ask <object> <task>                       does it afford the task? (probability, rule)
    where <object> <task>                     where to grasp it for the task (fraction)
    suggest [k]                               what to teach next, and why (default 3)
    pack <name> [scenario]                    load a knowledge pack
    expect <object> <task> affords|not        fail the session unless the answer is so
    help [command]                            the commands, or one command's usage

Object and task names with spaces are quoted (``"salt cylinder"``). After every command the
session reports a :class:`Step`: what changed, and the posteriors it touched. Lines are numbered
across the whole session: in a script by their line in the file, interactively by the count of
lines typed, so that an error names the line it came from.
"""

from __future__ import annotations

import math
import shlex
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gxprob.errors import GxprobError, ValidationError

if TYPE_CHECKING:
    from gxprob.knowledge.base import KnowledgeBase

__all__ = ["COMMANDS", "Session", "SessionError", "Step"]

#: Each command's usage and what it does (``help``).
COMMANDS = {
    "observe": (
        "observe <name> <file> | observe <name> box <x> <y> <z> | "
        "observe <name> cylinder r=<radius> h=<height>",
        "a cloud file (.ply .pcd .xyz .npz), or a simulated Kinect view of a primitive (m)",
    ),
    "label": ("label <object> <task> yes|no", "a positive or negative example (no grasp)"),
    "demonstrate": (
        "demonstrate <object> <task> <fraction>",
        "a positive example grasped at that fraction of the main axis",
    ),
    "ask": ("ask <object> <task>", "does it afford the task? (probability, rule)"),
    "where": ("where <object> <task>", "where to grasp it for the task (fraction)"),
    "suggest": ("suggest [k]", "what to teach next, and why (default 3)"),
    "pack": ("pack <name> [scenario]", "load a knowledge pack"),
    "expect": (
        "expect <object> <task> affords|not",
        "fail the session unless the answer is so",
    ),
    "help": ("help [command]", "the commands, or one command's usage"),
}


class SessionError(ValidationError):
    """A session command is malformed, or an ``expect`` did not hold."""


@dataclass(frozen=True)
class Step:
    """The outcome of one session command.

    Attributes
    ----------
    line : int
        Line number in the script (1-based).
    command : str
        The command as written.
    message : str
        What happened, in one sentence.
    values : dict
        The numbers the command produced (probability, relevance per attribute, fraction, ...).
    """

    line: int
    command: str
    message: str
    values: dict[str, Any] = field(default_factory=dict)


class Session:
    """A teaching session over one knowledge base.

    Parameters
    ----------
    kb : KnowledgeBase
    base_dir : Path, optional
        Folder against which relative cloud files are resolved (the script's folder).
    seed : int
        Seed of the simulated views.
    """

    def __init__(self, kb: KnowledgeBase, base_dir: Path | None = None, seed: int = 0) -> None:
        self.kb = kb
        self.base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
        self.seed = int(seed)
        self._views = 0
        self._line = 0  # lines read so far, over every call of run()

    # -- running ----------------------------------------------------------------------------------
    def run(self, lines: Iterable[str]) -> Iterator[Step]:
        """Execute commands one by one, yielding a :class:`Step` after each (comments skipped).

        Lines are numbered on from the lines of earlier calls (an interactive session calls it
        once a line), so a step and an error name the line of the session they came from.

        Raises
        ------
        SessionError
            On the first malformed command or failed ``expect``, naming its line; the steps
            before it have taken effect, the failing one has not.
        """
        for raw in lines:
            self._line += 1
            number = self._line
            text = raw.split("#", 1)[0].strip()
            if not text:
                continue
            try:
                yield self.execute(text, number)
            except SessionError as exc:
                raise SessionError(f"line {number} ({text!r}): {exc}") from exc
            except GxprobError as exc:
                raise SessionError(f"line {number} ({text!r}): {exc}") from exc

    def execute(self, text: str, line: int = 0) -> Step:
        """Execute one command."""
        try:
            words = shlex.split(text)
        except ValueError as exc:
            raise SessionError(
                f"cannot parse the command ({exc}); quote names with spaces"
            ) from exc
        verb, args = words[0].lower(), words[1:]
        handler = getattr(self, f"_cmd_{verb}", None)
        if handler is None:
            raise SessionError(
                f"unknown command {verb!r}; commands: {', '.join(COMMANDS)} (help [command] "
                "says more)"
            )
        message, values = handler(args)
        return Step(line=line, command=text, message=message, values=values)

    # -- commands ---------------------------------------------------------------------------------
    @staticmethod
    def _arity(args: list[str], n: int | tuple[int, ...], usage: str) -> None:
        allowed = (n,) if isinstance(n, int) else n
        if len(args) not in allowed:
            raise SessionError(f"usage: {usage}")

    def _cmd_observe(self, args: list[str]) -> tuple[str, dict[str, Any]]:
        if len(args) < 2:
            raise SessionError(
                "usage: observe <name> <file> | box <x> <y> <z> | cylinder r=<radius> h=<height>"
            )
        name, kind, rest = args[0], args[1], args[2:]
        if kind in ("box", "cylinder"):
            from gxprob.geometry.synthetic import Primitive, primitive_view

            size = _sizes(kind, rest)
            prim = Primitive.box(size) if kind == "box" else Primitive.cylinder(*size)
            elevation = math.radians(25.0 if kind == "box" else 10.0)
            cloud = primitive_view(prim, elevation=elevation, seed=self.seed + self._views)
        else:
            from gxprob.geometry.pointcloud import PointCloud

            path = Path(kind)
            cloud = PointCloud.from_file(path if path.is_absolute() else self.base_dir / path)
        record = self.kb.observe(cloud, name)
        self._views += 1
        values = {k: [round(float(x), 4) for x in v] for k, v in record.attributes.items()}
        return f"observed {record.name} ({record.n_views} view(s))", values

    def _teach(self, obj: str, task: str, grasp: float | None, afforded: bool) -> dict[str, Any]:
        from gxprob.knowledge.records import Demonstration

        self.kb.teach(Demonstration(task=task, object=obj, grasp=grasp, afforded=afforded))
        belief = self.kb.affords(obj, task)
        return {f"relevance {k}": round(v.relevance, 4) for k, v in belief.evidence.items()}

    def _cmd_label(self, args: list[str]) -> tuple[str, dict[str, Any]]:
        self._arity(args, 3, "label <object> <task> yes|no")
        obj, task, answer = args
        if answer.lower() not in ("yes", "no"):
            raise SessionError(f"a label is yes or no, got {answer!r}")
        afforded = answer.lower() == "yes"
        values = self._teach(obj, task, None, afforded)
        return f"{obj} {'affords' if afforded else 'does not afford'} {task} (taught)", values

    def _cmd_demonstrate(self, args: list[str]) -> tuple[str, dict[str, Any]]:
        self._arity(args, 3, "demonstrate <object> <task> <fraction>")
        obj, task, frac = args
        try:
            fraction = float(frac)
        except ValueError as exc:
            raise SessionError(f"the fraction must be a number in [0, 1], got {frac!r}") from exc
        values = self._teach(obj, task, fraction, True)
        values["task mode"] = round(self.kb.task_constraint(task).mode(), 4)
        return f"{obj} grasped at {fraction:.2f} for {task} (taught)", values

    def _cmd_ask(self, args: list[str]) -> tuple[str, dict[str, Any]]:
        self._arity(args, 2, "ask <object> <task>")
        belief = self.kb.affords(*args)
        values: dict[str, Any] = {
            "probability": round(belief.probability, 4),
            "rule": belief.rule_decision,
        }
        values.update({f"relevance {k}": round(v.relevance, 4) for k, v in belief.evidence.items()})
        verdict = "affords" if belief.decision else "does not afford"
        return f"{args[0]} {verdict} {args[1]} (P = {belief.probability:.2f})", values

    def _cmd_where(self, args: list[str]) -> tuple[str, dict[str, Any]]:
        self._arity(args, 2, "where <object> <task>")
        fraction = self.kb.infer_fraction(*args)
        return f"grasp {args[0]} at {fraction:.2f} of its main axis for {args[1]}", {
            "fraction": round(fraction, 4)
        }

    def _cmd_suggest(self, args: list[str]) -> tuple[str, dict[str, Any]]:
        self._arity(args, (0, 1), "suggest [k]")
        try:
            k = int(args[0]) if args else 3
        except ValueError as exc:
            raise SessionError(f"k must be a positive integer, got {args[0]!r}") from exc
        found = self.kb.suggest(k=k)
        if not found:
            return "nothing to suggest: teach a first demonstration, or observe more objects", {}
        values = {
            f"{i}. {s.kind}": f"{s.object or '-'} / {s.task} ({s.gain:.2f} nats)"
            for i, s in enumerate(found, start=1)
        }
        return " ".join(f"{i}. {s.reason}" for i, s in enumerate(found, start=1)), values

    def _cmd_pack(self, args: list[str]) -> tuple[str, dict[str, Any]]:
        self._arity(args, (1, 2), "pack <name> [scenario]")
        counts = self.kb.load_pack(args[0], scenario=args[1] if len(args) == 2 else None)
        return f"loaded pack {args[0]}", dict(counts)

    def _cmd_help(self, args: list[str]) -> tuple[str, dict[str, Any]]:
        self._arity(args, (0, 1), "help [command]")
        if args:
            verb = args[0].lower()
            if verb not in COMMANDS:
                raise SessionError(f"no command {verb!r}; commands: {', '.join(COMMANDS)}")
            usage, what = COMMANDS[verb]
            return f"{usage}: {what}", {}
        lines = [f"{usage}  -  {what}" for usage, what in COMMANDS.values()]
        return "commands:\n  " + "\n  ".join(lines) + "\nnames with spaces are quoted", {}

    def _cmd_expect(self, args: list[str]) -> tuple[str, dict[str, Any]]:
        self._arity(args, 3, "expect <object> <task> affords|not")
        obj, task, want = args
        if want not in ("affords", "not"):
            raise SessionError(f"expect takes 'affords' or 'not', got {want!r}")
        belief = self.kb.affords(obj, task)
        if belief.decision != (want == "affords"):
            raise SessionError(
                f"expected {obj} {'to afford' if want == 'affords' else 'not to afford'} {task}, "
                f"but P = {belief.probability:.3f}"
            )
        return f"as expected: {obj} {'affords' if belief.decision else 'does not afford'} {task}", {
            "probability": round(belief.probability, 4)
        }


def _sizes(kind: str, rest: list[str]) -> tuple[float, ...]:
    """A box's extents, or a cylinder's ``r=R h=H`` as its (radius, height); a bare cylinder pair
    is refused (radius or diameter would be a guess)."""
    if kind == "cylinder":
        named = dict(part.split("=", 1) for part in rest if "=" in part)
        if len(rest) != 2 or set(named) != {"r", "h"}:
            raise SessionError(
                f"a cylinder takes its radius and height by name, r=<radius> h=<height> (m), got {rest}"
            )
        rest = [named["r"], named["h"]]
    try:
        size = tuple(float(v) for v in rest)
    except ValueError as exc:
        raise SessionError(f"sizes must be numbers in metres, got {rest}") from exc
    return size
