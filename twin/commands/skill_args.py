"""Command-line options of the physical removal skill, shared by every command that removes.

``--contact-force N`` (guarded descent threshold, > 0), ``--no-push`` / ``--push-length M``
(0.008 < M ≤ 0.15), ``--no-extended-search`` (no second grasp search: `twin.skill.extended_search`),
``--predict K`` (grasp candidates tried on a twin before acting; 0 off, else
≥ 1) and ``--predict-mode snapshot|shadow``. `skill_from_args` validates them all before any
work starts (a `UsageError` names the option and the accepted range).
"""

from __future__ import annotations

import argparse
import math

from twin.errors import UsageError
from twin.robot.interface import DEFAULT_CONTACT_FORCE, MAX_CONTACT_FORCE
from twin.skill.predict import MODES, PredictParams
from twin.skill.push import MAX_LENGTH, PushParams
from twin.skill.skill import SkillParams
from twin.skill.tip import TipParams


def add_skill_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("physical removal skill")
    g.add_argument("--contact-force", type=float, default=DEFAULT_CONTACT_FORCE,
                   help=f"N of resisting force that stops the guarded descent (0 < F <= {MAX_CONTACT_FORCE:g}; default "
                        f"{DEFAULT_CONTACT_FORCE:g})")
    g.add_argument("--no-push", action="store_true", help="never push or tip when nothing is graspable")
    g.add_argument("--no-extended-search", action="store_true",
                   help="no second grasp search (longer levers, steeper approaches, longer shoves) when the "
                        "default one finds no pinch")
    g.add_argument("--push-length", type=float, default=PushParams().length,
                   help=f"m the push travels (0.008 < L <= {MAX_LENGTH}; default {PushParams().length})")
    g.add_argument("--predict", type=int, default=0, metavar="K",
                   help="try the K best grasp candidates on a twin before acting (0: off)")
    g.add_argument("--predict-mode", choices=MODES, default="snapshot",
                   help="predict on the twin's own physics (snapshot) or on a twin built from the observed boxes")


def skill_from_args(args: argparse.Namespace) -> tuple[SkillParams, PredictParams | None]:
    """The skill's and the predictor's parameters from the options, every one checked (and
    their combination with ``--mode`` where the command has one): `UsageError` naming it."""
    force = args.contact_force
    if not (math.isfinite(force) and 0 < force <= MAX_CONTACT_FORCE):
        raise UsageError(f"--contact-force: contact force must be in (0, {MAX_CONTACT_FORCE:g}] N (the 3F's "
                         f"strongest grip), got {force!r}")
    if getattr(args, "mode", "physical") == "delete" and args.predict > 0:
        raise UsageError("--predict tries grasps on a twin before a physical removal; --mode delete removes "
                         "without grasping: drop --predict or use --mode physical")
    try:
        push = None if args.no_push else PushParams(length=args.push_length)
        skill = SkillParams(contact_force=args.contact_force, push=push,  # --no-push: no tip either
                            tip=None if push is None else TipParams(), extended_search=not args.no_extended_search)
    except UsageError as exc:
        raise UsageError(f"--contact-force / --push-length: {exc}") from None
    if args.predict < 0:
        raise UsageError(f"--predict must be >= 0 candidates (0: off), got {args.predict}")
    predict = PredictParams(candidates=args.predict, mode=args.predict_mode) if args.predict else None
    return skill, predict
