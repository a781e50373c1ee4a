"""The 5-link gait problems of thesis chapters 4-6 on top of the collocation engine.

Modules: :mod:`.settings` (constraint values, one place per chapter), :mod:`.builder`
(problems), :mod:`.guess` (default initial guesses), :mod:`.metrics`, :mod:`.trajectory`
(stored gait -> solution), :mod:`.runner` (spec -> library entry).
"""
