"""The street map: OpenStreetMap roads read once, served as local metric tiles."""
