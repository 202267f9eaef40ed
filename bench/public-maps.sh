#!/bin/sh
# Downloads the public Nav2 maps the exploration benchmark is also run on (maps nobody
# on this project drew), pinned to a commit of each repository, into DIR (default
# target/public-maps), one `<name>.yaml` + `<name>.pgm` per map:
#
#   nav2_depot, nav2_tb3_sandbox  ros-navigation/navigation2, nav2_bringup/maps (Apache-2.0)
#   aws_house                     aws-robotics/aws-robomaker-small-house-world (MIT-0)
#   aws_warehouse                 aws-robotics/aws-robomaker-small-warehouse-world, map 005 (MIT-0)
#   nav2_warehouse                ros-navigation/navigation2, nav2_bringup/maps/warehouse (Apache-2.0;
#                                 30 × 50 m, 0.03 m cells: the long run's public map, README
#                                 "A long run"; the exploration section's runs so far did not include it)
#
# Then:
#   aifnav bench explore --section "Exploration on public Nav2 maps" \
#     $(for m in DIR/*.yaml; do printf -- '--map %s ' "$m"; done)
#
# AIFNAV_MAPS_BASE replaces https://raw.githubusercontent.com (a mirror, or file:// for
# a local copy laid out as <base>/<owner>/<repo>/<commit>/<path>).
set -eu

dir=${1:-target/public-maps}
base=${AIFNAV_MAPS_BASE:-https://raw.githubusercontent.com}
nav2=ros-navigation/navigation2/a3a97043ee93d92fe8d70ec56d183933169beb1c
house=aws-robotics/aws-robomaker-small-house-world/dd44be6205b2e6577bf641300dacc1699cb2ca81
warehouse=aws-robotics/aws-robomaker-small-warehouse-world/3c23a698bf0b4e366ddf8b084af507c519bd3483

mkdir -p "$dir"

# fetch NAME REPO/COMMIT PATH-WITHOUT-EXTENSION
fetch() {
    name=$1 src=$2 path=$3
    curl -fsSL "$base/$src/$path.pgm" -o "$dir/$name.pgm"
    # The YAML names its image relative to itself: point it at the renamed copy.
    curl -fsSL "$base/$src/$path.yaml" | sed "s|^image:.*|image: $name.pgm|" > "$dir/$name.yaml"
    echo "$dir/$name.yaml"
}

fetch nav2_depot "$nav2" nav2_bringup/maps/depot
fetch nav2_tb3_sandbox "$nav2" nav2_bringup/maps/tb3_sandbox
fetch aws_house "$house" maps/turtlebot3_waffle_pi/map
fetch aws_warehouse "$warehouse" maps/005/map
fetch nav2_warehouse "$nav2" nav2_bringup/maps/warehouse
