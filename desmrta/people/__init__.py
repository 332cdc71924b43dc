"""People and tracking: ground-truth crowds, the social costmap, Kalman tracking, recorded walks."""
