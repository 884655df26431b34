"""bench: measurement apart from what users run.

``fjm bench`` (:mod:`.main`) and its parts: the live loop's targets (:mod:`.loop_targets`), the
stall probes (:mod:`.stalls`), the latency floors (:mod:`.floors`), the hop budget (:mod:`.hops`,
marks by :mod:`.hop_trace`), the link bench over two network namespaces (:mod:`.link`,
:mod:`.namespaces`), and the nodes only the bench starts (:mod:`.delay_relay`, :mod:`.idle_reader`).
The runtime imports none of it (``test/test_layers.py``); a node loads the hop tracer by name
when ``FJM_HOP_TRACE`` asks for it (:mod:`fjm_control.ros.instrument`).
"""
