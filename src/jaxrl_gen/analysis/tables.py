"""Per-action tables of a played exploration agent (thesis Tables 5.1 and 5.2): the intrinsic reward per
MiniGrid action, per action group and per interaction event over the live steps of recorded episodes
(the arrays of :func:`jaxrl_gen.analysis.exploration.analyse`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from jaxrl_gen.algos.exploration import ACTION_NAMES as ACTIONS

TURNS, FORWARD, INTERACT = (0, 1), (2,), (3, 4, 5)
GROUPS = {"turn left/right": TURNS, "forward": FORWARD, "interactions (pickup/drop/toggle)": INTERACT}


def _stats(r: np.ndarray, mask: np.ndarray) -> dict[str, Any]:
    """Mean / std over the masked steps, and the std over episodes of the per-episode means."""
    steps = int(mask.sum())
    if steps == 0:
        return {"steps": 0, "mean": None, "std_steps": None, "std_episodes": None, "sum": 0.0}
    vals = r[mask]
    per_ep = [r[:, e][mask[:, e]].mean() for e in range(r.shape[1]) if mask[:, e].any()]
    return {"steps": steps, "mean": float(vals.mean()), "std_steps": float(vals.std()),
            "std_episodes": float(np.std(per_ep)), "sum": float(vals.sum())}


def _count(mask: np.ndarray) -> dict[str, Any]:
    return {"steps": int(mask.sum()), "mean": None, "std_steps": None, "std_episodes": None, "sum": None}


def interaction_events(rec: dict[str, np.ndarray]) -> np.ndarray:
    """``[T, E]`` labels of the interaction steps (``""`` elsewhere): what changed the world
    (``open door``, ``unlock door``, ``close door``, ``open box``, ``pick up key``, ``drop ball``,
    ...) or ``<action> (no effect)``."""
    from jaxrl_gen.envs.minigrid import engine as E

    names = {v: k for k, v in E.OBJECT_TO_IDX.items()}
    a, ch, ft, fs, ct = (rec[k] for k in ("action", "changed", "front_type", "front_state", "carry_type"))
    out = np.full(a.shape, "", dtype=object)
    door = {E.LOCKED: "unlock door", E.CLOSED: "open door", E.OPEN: "close door"}
    for idx in zip(*np.nonzero(rec["live"] & np.isin(a, INTERACT))):
        act = int(a[idx])
        if not ch[idx]:
            out[idx] = f"{ACTIONS[act]} (no effect)"
        elif act == E.TOGGLE:
            what = names.get(int(ft[idx]), "?")
            out[idx] = door.get(int(fs[idx]), "toggle door") if ft[idx] == E.DOOR else f"open {what}"
        elif act == E.PICKUP:
            out[idx] = f"pick up {names.get(int(ft[idx]), '?')}"
        else:
            what = names.get(int(ct[idx]), "?")
            out[idx] = f"drop {what}" if ft[idx] == E.EMPTY else f"{ACTIONS[act]} (changes grid)"
    return out


def per_action_table(rec: dict[str, np.ndarray], r_int: np.ndarray | None) -> dict[str, Any]:
    """Intrinsic reward per action, per group and per interaction event over the live steps."""
    live, a = rec["live"], rec["action"]
    f = (lambda m: _stats(r_int, m)) if r_int is not None else _count
    table: dict[str, Any] = {"actions": {name: f(live & (a == i)) for i, name in enumerate(ACTIONS)}}
    table["groups"] = {g: f(live & np.isin(a, idx)) for g, idx in GROUPS.items()}
    table["groups"]["interactions that changed the world"] = f(live & np.isin(a, INTERACT) & rec["changed"])
    table["groups"]["all steps"] = f(live)
    ev = interaction_events(rec)
    table["events"] = {e: f(ev == e) for e in sorted(set(ev[ev != ""].tolist()))}
    return table


def fmt(v: Any) -> str:
    """A table cell: ``-`` for a missing value, a name as it is, else 4 significant digits."""
    return "-" if v is None else v if isinstance(v, str) else f"{v:.4g}"


def table_markdown(table: dict[str, Any], head: str) -> str:
    cols = "| {} | steps | mean | std (steps) | std (episode means) |\n|---|---:|---:|---:|---:|\n"

    def row(k: str, s: dict[str, Any]) -> str:
        return f"| {k} | {s['steps']} | {fmt(s['mean'])} | {fmt(s['std_steps'])} | {fmt(s['std_episodes'])} |\n"

    out = head + "\n\n## Per action (Table 5.1)\n\n" + cols.format("action")
    out += "".join(row(k, s) for k, s in table["actions"].items())
    out += "\n## Groups\n\n" + cols.format("group") + "".join(row(k, s) for k, s in table["groups"].items())
    out += "\n## Interactions by what they did (Table 5.2)\n\n"
    if table["events"]:
        out += cols.format("event") + "".join(row(k, s) for k, s in table["events"].items())
    else:
        out += "(no pickup, drop or toggle step)\n"
    return out
