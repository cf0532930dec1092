"""The arm: its spec, MJCF loading, scene obstacles, profiles, screw-theory kinematics and the sensor."""
