"""ClutterNav digital twin: MuJoCo UR5e + Robotiq 3F removing objects from dense clutter."""
