"""The closed forms a node has built, per model of its current session (for solve_all)."""

from ik_service.analytic import closed_form_for
from ik_service.core.errors import NoClosedFormError


class ClosedForms:
    """
    The ClosedForm of each model of one session, built on first use (one thread only).

    A chain without a closed form is remembered too (its reason), so it is not classified
    again; a new session forgets them all. With locked joints the closed form is built per
    request, since it depends on their values.
    """

    def __init__(self):
        """Start with none built."""
        self._session = None
        self._built = {}

    def of(self, session, model, locked):
        """Return the ClosedForm of `model` with `locked` {joint: value}; NoClosedFormError."""
        if locked:
            return closed_form_for(model, locked)
        if session is not self._session:
            self._session, self._built = session, {}
        found = self._built.get(model.tip_frames)
        if found is None:
            try:
                found = closed_form_for(model)
            except NoClosedFormError as exc:
                found = str(exc)
            self._built[model.tip_frames] = found
        if isinstance(found, str):
            raise NoClosedFormError(found)
        return found
