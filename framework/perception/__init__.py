"""Real perception from a camera or a video file (OpenCV).

* :mod:`~framework.perception.camera` - frame sources (video file, camera index);
* :mod:`~framework.perception.faces` - face detection (OpenCV's Haar cascades), tracking across
  frames, found/lost with hysteresis;
* :mod:`~framework.perception.gaze` - a head-direction gaze heuristic (contact, left, right, up,
  down, diagonal);
* :mod:`~framework.perception.face_tracking` - turns the robot's head to follow the face;
* :mod:`~framework.perception.interfaces` - pluggable emotion recognition and question detection
  (bring your own DNN);
* :mod:`~framework.perception.pipeline` - publishes FaceFound / FaceLost / FacePosition /
  GazeSample (and EmotionSample) on the bus at a configurable rate.

``hri perceive --video FILE | --camera N`` runs the pipeline (see ``docs/perception.md``).
"""
