"""The lab profile a backend runs with (the zenoh and replay backends share it).

``settings["profile"]`` (a YAML path or a :class:`LabProfile`), else the plan's ``zenoh:``
section, else the defaults of spec/lab_profile.py; then single keys given as backend
settings (``-o convention=rmw_zenoh``) on top.
"""

from __future__ import annotations

from collections.abc import Mapping

from isoplan.backends.base import BackendOptions
from isoplan.spec.errors import Issue, PlanError
from isoplan.spec.lab_profile import LabProfile, load_lab_profile
from pydantic import ValidationError

PROFILE_OVERRIDES = ("convention", "namespace", "domain_id", "ros_distro", "frame_id", "return")
"""Lab-profile keys that may also be given as backend settings (``-o convention=rmw_zenoh``)."""


def resolve_profile(options: BackendOptions) -> LabProfile:
    """The lab profile: ``settings['profile']`` (a YAML path or a LabProfile), else the plan's
    ``zenoh:`` section, else the defaults (spec/lab_profile.py); then the settings named in
    ``PROFILE_OVERRIDES`` on top. Raises ``PlanError`` for a bad file or value."""
    given = options.settings.get("profile")
    section = getattr(options.plan, "zenoh", None) if options.plan is not None else None
    if isinstance(given, LabProfile):
        profile = given
    elif given:
        profile = load_lab_profile(str(given))
    elif isinstance(section, LabProfile):
        profile = section
    elif isinstance(section, Mapping):
        profile = LabProfile.model_validate(section)
    else:
        profile = LabProfile()
    update = {k: options.settings[k] for k in PROFILE_OVERRIDES if k in options.settings}
    if not update:
        return profile
    data = profile.model_dump(by_alias=True)
    data.update(update)
    try:
        return LabProfile.model_validate(data)
    except ValidationError as exc:
        raise PlanError(
            [Issue(e["msg"], field=".".join(str(p) for p in e["loc"])) for e in exc.errors()]
        ) from exc
