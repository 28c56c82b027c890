# Which OpenStreetMap ways (and Lanelet2 lanelets) are road surface, and how wide they are.
# Read by mapval_ros.map.config.RoadConfig; docs/map.md explains every entry.

# highway=* values (and area:highway=* values) that are drivable carriageway (docs/map.md, What counts as road).
# footway, cycleway, path, steps, track, pedestrian, bridleway, platform, construction ... are not road.
road_classes:
  - motorway
  - motorway_link
  - trunk
  - trunk_link
  - primary
  - primary_link
  - secondary
  - secondary_link
  - tertiary
  - tertiary_link
  - unclassified
  - residential
  - living_street
  - service
  - busway

# Lanelet2 HD maps: lanelet subtype=* values that are drivable carriageway (the Lanelet2 tagging
# specification's vehicle lanelets). bicycle_lane, walkway, crosswalk, stairs, rail ... are not road.
# A lanelet's surface is the polygon between its bounds: no width table applies.
lanelet_subtypes: [road, highway, bus_lane, play_street, emergency_lane]

# Ways (and areas) with a tunnel=* value outside this list are left out: the camera cannot see them.
# building_passage is a street through a building at ground level: visible road surface.
tunnel_values_kept: ["no", building_passage]

# Ways with layer < 0 (underpasses, roads below other roads) are left out.
skip_negative_layer: true

# Classes that are one-way without an oneway tag (OSM wiki Key:oneway). junction=roundabout/circular
# implies oneway too; oneway=no overrides.
implied_oneway: [motorway]

# lanes x lane width when there is no width tag. SUMO's default lane width (3.2 m), inside
# osm2streets' range for driving lanes (2.5-3.7 m).
lane_width_m: 3.2

# A width tag outside this range is rejected (the way falls back to lanes or the class default).
# Under 2 m no car fits; over 50 m is more than a 12-lane motorway carriageway.
width_range_m: [2.0, 50.0]
# A lanes tag outside 1..max_lanes is rejected.
max_lanes: 12

# Carriageway width by class when a way has neither a usable width nor a lanes tag, metres.
# [two_way, one_way]. Sources: Austrian RVS carriageway table (residential/service/unclassified
# 4.5/3.0, tertiary/secondary 4.8/3.1, primary 5.5/3.1); motorway and trunk: SUMO's 2 lanes per
# direction at the RVS motorway lane width 3.25 m (one carriageway 6.5 m); links and busways:
# one RVS motorway lane (3.25 m) per direction.
default_width_m:
  motorway: [13.0, 6.5]
  motorway_link: [6.5, 3.25]
  trunk: [13.0, 6.5]
  trunk_link: [6.5, 3.25]
  primary: [5.5, 3.1]
  primary_link: [5.5, 3.1]
  secondary: [4.8, 3.1]
  secondary_link: [4.8, 3.1]
  tertiary: [4.8, 3.1]
  tertiary_link: [4.8, 3.1]
  unclassified: [4.5, 3.0]
  residential: [4.5, 3.0]
  living_street: [4.5, 3.0]
  service: [4.5, 3.0]
  busway: [6.5, 3.25]
