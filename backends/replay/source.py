"""Where a log's topics come from: the lab profile, and isoplan's own run-bag topics."""

from __future__ import annotations

from isoplan.backends import rosio
from isoplan.backends.logs.bag import BagTopics
from isoplan.spec.lab_profile import LabProfile

ISOPLAN = {"ground_truth": "/isoplan/ground_truth", "odom": "/isoplan/odom", "map": "/isoplan/map"}
"""Topics of a run bag written by isoplan (docs/architecture.md, "Run bag"); tried first."""


def _names(profile: LabProfile, topic: str | None) -> tuple[str, ...]:
    if topic is None:
        return ()
    base = topic.strip("/")
    ns = profile.namespace.strip("/")
    return (f"/{ns}/{base}", f"/{base}") if ns else (f"/{base}",)


def bag_topics(profile: LabProfile) -> BagTopics:
    """Candidate topics per field: isoplan's run-bag topic, then the profile's (namespaced)."""
    t = profile.topics
    return BagTopics(
        ground_truth=(ISOPLAN["ground_truth"], *_names(profile, t.ground_truth)),
        odom=(ISOPLAN["odom"], *_names(profile, t.odom)),
        map=(ISOPLAN["map"], *_names(profile, t.map)),
        conditions=tuple(
            (c.condition, _names(profile, getattr(t, c.profile_key)))
            for c in rosio.CONDITION_TOPICS
            if getattr(t, c.profile_key)
        ),
    )
