# SiT scene split of SPALaboratory/SiT-Dataset prediction/ynet/data/split.json (test and val
# listed; every other annotated scene is train). The NSP preprocess/split.json differs; this one
# was chosen. The EgoNeMo paper uses SiT only as unknown-location test data.
test:
  - Three_way_Intersection_5
  - Subway_Entrance_4
  - Cafeteria_5
  - Corridor_4
  - Corridor_7
  - Courtyard_7
  - Hallway_6
  - Lobby_4
  - Outdoor_Alley_2
  - Crossroad_3
  - Cafe_street_3
val:
  - Three_way_Intersection_3
  - Subway_Entrance_3
  - Cafeteria_4
  - Corridor_3
  - Corridor_8
  - Courtyard_2
  - Hallway_3
  - Lobby_5
  - Crossroad_1
  - Outdoor_Alley_4
  - Cafe_street_2
