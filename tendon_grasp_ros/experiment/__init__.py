"""Trials: what is asked, planned and sequenced, and the session that records it.

- :mod:`.request`: :class:`~.request.TrialSettings` and :class:`~.request.TrialRequest`.
- :mod:`.plan`: ramp-hold-ramp trial plans over the vertex pairs of the object force sets.
- :mod:`.plan_walker`, :mod:`.sequencer`: the plan walked in time and the one trial state
  machine.
- :mod:`.trial_session`: plan, prediction, recorder and final analysis of one trial.
- :mod:`.synthetic`: bags of synthetic trials with a known answer.
"""
