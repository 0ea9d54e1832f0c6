"""AK-series motors over CAN (MIT protocol): codec, model ranges, bus and managers, controller, emulator.

Layers, pure to threaded: ``protocol`` (codec) and ``models`` (ranges) are pure; ``bus`` opens python-can buses;
``manager`` runs one reader thread per bus; ``controller`` runs the 100 Hz loop with the safety logic of
``safety``; ``emulator`` is an AK motor on the other end of a bus (or a python-can interface, ``ak_emulator``).
"""
