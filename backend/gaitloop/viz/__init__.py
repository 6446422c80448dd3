"""3D views (viser): the orthosis legs animated live, the expected effect of a recommendation and
the reward landscape of a phase (docs/viewer.md).

* :mod:`.kinematics` — pure-numpy forward kinematics, treadmill geometry, phase colours;
* :mod:`.landscape` — the reward surface of one phase around the current point (paper Fig. 3);
* :mod:`.ghost` — gait cycles: the measured mean cycle and the expected one after a change;
* :mod:`.feed` — the domain objects the viewer reads (no database here);
* :mod:`.viewer` — the viser server on its own thread, one scene per client and trial;
* :mod:`.urls` — which page URL opens which trial;
* :mod:`.state` — what the viewer keeps per client (playback queue, options) and per trial;
* :mod:`.legs`, :mod:`.landscape_panel`, :mod:`.controls` — the scene's legs and wheel, its
  Fig. 3 panel and its GUI panel;
* :mod:`.trial_ghost` — the ghost of a trial's proposed settings (simulated or model-based).

Importing this package imports neither viser nor the database.
"""
