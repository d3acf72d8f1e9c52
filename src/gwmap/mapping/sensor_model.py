SENSOR_MODELS = {"specular": None, "paper": None}
