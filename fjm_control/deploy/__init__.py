"""deploy: the library behind ``fjm run`` and the launch files.

A run is specified (:mod:`.spec`), resolved against its parameter files (:mod:`.files`), planned
into node launches with their overrides (:mod:`.plan`), given its environment and real-time
policy (:mod:`.environment`), started and stopped (:mod:`.processes`, :mod:`.session`), and
summarised (:mod:`.results`).
"""
