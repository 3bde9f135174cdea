"""`bbh validate`: a corpus of Mitsuba scenes through both tracers (Mitsuba's meshes and `bbh`
shapes), each render judged by Mitsuba's own render-test statistic where the scene has a
reference, else the two renders tested against each other in expectation.

corpus.py finds the scenes (fragments skipped), deps.py the files each reads, scene_check.py is
one scene's work (the task), run.py runs the tasks through bbh.comparisons.engine and
outputs.py writes summary.json, table.md and index.html."""
