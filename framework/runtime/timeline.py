"""Draw a recorded session (an event log) as a timeline image with matplotlib (Agg backend).

Five panels share the time axis (clock seconds of the run):

1. **activity** - robot speech (statements and questions), user speech, user questions, the
   adaptive actions the robot applied and gestures; talk boundaries as dashed lines;
2. **expressive state** - volume, speech rate, pitch, gesture style, movements, gaze and gaze
   strategy as step lines, one lane each;
3. **emotion shares per round** - stacked bars spanning each round (from ``RoundEnded``);
4. **gaze shares per round** - the same for gaze directions;
5. **reward** - the Eq. 1 reward of each decision, at the time it was scored, coloured by label.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from framework.core.errors import HriError
from framework.core.events import (
    EMOTIONS,
    GAZE_DIRECTIONS,
    GAZE_STRATEGIES,
    ActionExecuted,
    ActivityStarted,
    FeedbackScored,
    Message,
    QuestionDetected,
    RobotSpeechStarted,
    RobotStateChanged,
    RoundEnded,
    RoundStarted,
    SpeechEnded,
    SpeechStarted,
)
from framework.interaction.expressive_state import GESTURE_STYLES, LEVELS
from framework.interaction.observation import RoundObservation

_EMOTION_COLORS = {
    "angry": "#d62728",
    "disgust": "#8c564b",
    "fear": "#9467bd",
    "happy": "#2ca02c",
    "sad": "#1f77b4",
    "surprise": "#ff7f0e",
    "neutral": "#bbbbbb",
}
_GAZE_COLORS = {
    "contact": "#2ca02c",
    "down": "#8c564b",
    "up": "#17becf",
    "left": "#1f77b4",
    "right": "#d62728",
    "diagonal": "#ff7f0e",
}
_LABEL_COLORS = {"good": "#2ca02c", "neutral": "#7f7f7f", "bad": "#d62728", None: "#1f77b4"}
#: (state key, lane label, value -> position in 0..1)
_STATE_LANES: tuple[tuple[str, str, dict[Any, float]], ...] = (
    ("volume", "volume", {lv: i / 2 for i, lv in enumerate(LEVELS)}),
    ("speech_rate", "speech rate", {lv: i / 2 for i, lv in enumerate(LEVELS)}),
    ("pitch", "pitch", {lv: i / 2 for i, lv in enumerate(LEVELS)}),
    ("gesture_style", "gestures", {g: i / 2 for i, g in enumerate(GESTURE_STYLES)}),
    ("movements", "movements", {False: 0.0, True: 1.0}),
    ("gaze", "robot gaze", {False: 0.0, True: 1.0}),
    ("gaze_strategy", "gaze strategy", {s: i / 2 for i, s in enumerate(GAZE_STRATEGIES)}),
)


@dataclass
class _Timeline:
    robot_speech: list[tuple[float, float, bool]] = field(default_factory=list)
    user_speech: list[tuple[float, float]] = field(default_factory=list)
    user_questions: list[float] = field(default_factory=list)
    adaptive: list[tuple[float, str]] = field(default_factory=list)
    gestures: list[tuple[float, str]] = field(default_factory=list)
    states: list[tuple[float, dict[str, Any]]] = field(default_factory=list)
    #: (start, end, round, observation, timed out)
    rounds: list[tuple[float, float, int, RoundObservation, bool]] = field(default_factory=list)
    rewards: list[tuple[float, float, str | None]] = field(default_factory=list)
    talk_starts: list[tuple[float, int]] = field(default_factory=list)
    end: float = 0.0


def _collect(messages: Sequence[Message], talk: int | None) -> _Timeline:
    tl = _Timeline()
    current_talk = 0
    speech_start: float | None = None
    round_start: dict[int, float] = {}
    for m in messages:
        ev, t = m.event, m.time
        if isinstance(ev, ActivityStarted):
            current_talk = ev.talk
            if talk is None or ev.talk == talk:
                tl.talk_starts.append((t, ev.talk))
        if talk is not None and current_talk != talk:
            continue
        tl.end = max(tl.end, t)
        if isinstance(ev, RobotSpeechStarted):
            tl.robot_speech.append((t, ev.duration, ev.question))
            tl.end = max(tl.end, t + ev.duration)
        elif isinstance(ev, SpeechStarted):
            speech_start = t
        elif isinstance(ev, SpeechEnded):
            start = speech_start if speech_start is not None else t - ev.duration
            tl.user_speech.append((start, max(0.0, t - start)))
            speech_start = None
        elif isinstance(ev, QuestionDetected):
            tl.user_questions.append(t)
        elif isinstance(ev, ActionExecuted):
            if ev.adaptive:
                tl.adaptive.append((t, ev.name))
            elif ev.name == "gesture":
                tl.gestures.append((t, str(ev.params.get("name", "gesture"))))
        elif isinstance(ev, RobotStateChanged):
            if tl.states and tl.states[-1][0] == t:
                tl.states.pop()  # several changes at one instant: only the last one is visible
            tl.states.append((t, dict(ev.state)))
        elif isinstance(ev, RoundStarted):
            round_start[ev.round] = t
        elif isinstance(ev, RoundEnded):
            tl.rounds.append(
                (
                    round_start.pop(ev.round, t),
                    t,
                    ev.round,
                    RoundObservation.from_dict(ev.observation),
                    ev.timed_out,
                )
            )
        elif isinstance(ev, FeedbackScored):
            tl.rewards.append((t, ev.reward, ev.label))
    return tl


def image_format(out: Path | str) -> str:
    """The image format matplotlib writes for ``out``'s suffix (``png``, ``jpg``, ``svg``, ``pdf``,
    ...); :class:`HriError` for a suffix it cannot write or a directory that does not exist."""
    from matplotlib.backend_bases import FigureCanvasBase  # heavy: matplotlib, only to draw

    out = Path(out)
    formats = FigureCanvasBase.get_supported_filetypes()
    fmt = out.suffix.lower().lstrip(".")
    if fmt not in formats:
        known = ", ".join(f".{f}" for f in sorted(formats))
        what = f"'{out.suffix}' files" if out.suffix else "a file without a suffix"
        raise HriError(f"{out}: cannot draw a timeline into {what} (write one of: {known})")
    if not out.parent.is_dir():
        raise HriError(f"{out}: no such directory {out.parent}")
    return fmt


def draw_timeline(
    messages: Sequence[Message], out: Path | str, *, title: str | None = None, talk: int | None = None
) -> Path:
    """Draw ``messages`` (a session's log) into the image ``out``, in the format its suffix
    names (``.png``, ``.jpg``, ``.svg``, ``.pdf``, ...); returns its path.

    ``talk`` (0-based) restricts the drawing to one talk of a multi-talk run. The directory of
    ``out`` must exist.
    """
    import matplotlib.pyplot as plt  # heavy: matplotlib, only to draw

    out = Path(out)
    fmt = image_format(out)
    fig = timeline_figure(messages, title=title, talk=talk)
    try:
        fig.savefig(out, dpi=110, format=fmt)
    except OSError as exc:
        raise HriError(f"{out}: cannot write the timeline: {exc.strerror}") from None
    finally:
        plt.close(fig)
    return out


def timeline_figure(messages: Sequence[Message], *, title: str | None = None, talk: int | None = None) -> Any:
    """The timeline of ``messages`` as a matplotlib figure (see :func:`draw_timeline`)."""
    import matplotlib  # heavy: matplotlib, only to draw

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # after choosing the Agg backend

    tl = _collect(messages, talk)
    if talk is not None and not tl.talk_starts:
        raise HriError(f"the log has no talk {talk + 1}")
    if tl.end <= 0 and not tl.states:
        raise HriError("the log has no timed events to draw")
    fig, axes = plt.subplots(
        5, 1, figsize=(14, 11), sharex=True, gridspec_kw={"height_ratios": [1.4, 1.8, 1.1, 1.1, 0.8]}
    )
    ax_act, ax_state, ax_emo, ax_gaze, ax_rew = axes
    end = max(tl.end, 1e-6)

    # 1. activity
    robot_q = [(t, d) for t, d, q in tl.robot_speech if q]
    robot_s = [(t, d) for t, d, q in tl.robot_speech if not q]
    ax_act.broken_barh(robot_s, (2.6, 0.8), facecolors="#9ecae1", label="robot says")
    ax_act.broken_barh(robot_q, (2.6, 0.8), facecolors="#3182bd", label="robot asks")
    ax_act.broken_barh(tl.user_speech, (1.6, 0.8), facecolors="#74c476", label="user speaks")
    if tl.user_questions:
        ax_act.plot(
            tl.user_questions, [2.0] * len(tl.user_questions), "v", color="#006d2c", label="user question"
        )
    for t, name in tl.adaptive:
        ax_act.axvline(t, color="#756bb1", alpha=0.35, lw=1)
        ax_act.text(t, 0.55, name, rotation=90, fontsize=7, va="bottom", ha="right", color="#54278f")
    if tl.gestures:
        ax_act.plot(
            [t for t, _ in tl.gestures], [1.0] * len(tl.gestures), "*", color="#e6550d", label="gesture"
        )
    ax_act.set_yticks([3.0, 2.0, 1.0])
    ax_act.set_yticklabels(["robot", "user", "actions"])
    ax_act.set_ylim(0.4, 3.6)
    ax_act.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7)  # beside the tracks
    fig.suptitle(title or "session timeline", x=0.01, ha="left", fontsize=11)

    # 2. expressive state
    for lane, (key, _label, pos) in enumerate(_STATE_LANES):
        if not tl.states:
            break
        xs = [t for t, _ in tl.states] + [end]
        ys = [lane + 0.1 + 0.8 * pos.get(s.get(key), 0.5) for _, s in tl.states]
        ys.append(ys[-1])
        ax_state.step(xs, ys, where="post", lw=1.6)
        ax_state.axhline(lane, color="#eeeeee", lw=0.8)
        previous: Any = object()
        for (t, st), y in zip(tl.states, ys, strict=False):
            value = st.get(key)
            if value != previous:  # label the value where it changes
                text = ("on" if value else "off") if isinstance(value, bool) else str(value)
                ax_state.text(t, y + 0.04, f" {text}", fontsize=6, va="bottom", color="#333333")
                previous = value
    ax_state.set_yticks([i + 0.5 for i in range(len(_STATE_LANES))])
    ax_state.set_yticklabels([f"{label}" for _, label, _ in _STATE_LANES], fontsize=8)
    ax_state.set_ylim(-0.1, len(_STATE_LANES))
    ax_state.set_ylabel("expressive state\n(low/normal/high)", fontsize=8)

    # 3./4. shares per round
    for ax, key, names, colors, ylabel in (
        (ax_emo, "emotions", EMOTIONS, _EMOTION_COLORS, "emotion share"),
        (ax_gaze, "gaze", GAZE_DIRECTIONS, _GAZE_COLORS, "gaze share"),
    ):
        lefts = [s for s, _, _, _, _ in tl.rounds]
        widths = [max(e - s, end * 0.002) for s, e, _, _, _ in tl.rounds]
        bottom = [0.0] * len(tl.rounds)
        for name in names:
            vals = [
                float((obs.emotions if key == "emotions" else obs.gaze).get(name, 0.0))
                for _, _, _, obs, _ in tl.rounds
            ]
            if any(vals):
                ax.bar(
                    lefts,
                    vals,
                    width=widths,
                    bottom=bottom,
                    align="edge",
                    color=colors[name],
                    label=name,
                    edgecolor="white",
                    linewidth=0.4,
                )
                bottom = [b + v for b, v in zip(bottom, vals, strict=True)]
        for s, e, r, _, timed_out in tl.rounds:
            ax.text(
                (s + e) / 2,
                1.02,
                f"{r} timed out" if timed_out else str(r),
                fontsize=6,
                ha="center",
                va="bottom",
                color="#cb181d" if timed_out else "#555555",
                fontweight="bold" if timed_out else "normal",
            )
            if timed_out:
                ax.axvspan(s, e, facecolor="none", edgecolor="#cb181d", hatch="//", lw=0.8, alpha=0.6)
        ax.set_ylim(0, 1.12)
        ax.set_ylabel(ylabel, fontsize=8)
        if tl.rounds:
            ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=7)

    # 5. reward
    if tl.rewards:
        ax_rew.axhline(0, color="#999999", lw=0.8)
        ax_rew.vlines([t for t, _, _ in tl.rewards], 0, [r for _, r, _ in tl.rewards], color="#bbbbbb")
        ax_rew.scatter(
            [t for t, _, _ in tl.rewards],
            [r for _, r, _ in tl.rewards],
            c=[_LABEL_COLORS.get(lab, "#1f77b4") for _, _, lab in tl.rewards],
            s=18,
            zorder=3,
        )
    ax_rew.set_ylabel("reward (Eq. 1)", fontsize=8)
    ax_rew.set_xlabel("time (s)")

    for ax in axes:
        for t, k in tl.talk_starts:
            ax.axvline(t, color="#444444", ls="--", lw=0.8)
            if ax is ax_act:
                ax.text(t, 3.62, f" talk {k + 1}", fontsize=7, va="bottom")
    ax_act.set_xlim(min([t for t, _ in tl.talk_starts], default=0.0), end)
    fig.tight_layout()
    return fig
