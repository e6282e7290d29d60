"""Highway traffic simulated with highway-env (IDM + MOBIL, tuned toward highD), in highD format.

Modules, in pipeline order: ``vehicles`` (tuned driver models), ``road`` (a straight carriageway
with fast neighbour queries), ``traffic`` (arrivals, stepping, removal on one carriageway),
``recording`` (two carriageways watched over a 420 m section), ``highd_writer`` (the CSV files),
``generate`` (many recordings from one seed).
"""
