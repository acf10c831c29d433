#!/usr/bin/env bash
# Called by benches/device/jobs/scenes.job (docs/scenes.md).
# textures and the environment on the card: rays/s against untextured twins (1024x1024, 256 spp)
B=.gpu/bin/rayflow; R="--backend gpu --quiet"; D=tests/data/conformance; T=$(mktemp -d)
cp $D/textured_floor.obj $D/tiles.png $T/; sed 's/map_Kd tiles.png//; s/^Kd 1 1 1/Kd 0.5 0.5 0.5/' $D/textured_floor.mtl > $T/plain.mtl
cp $D/textured_floor.mtl $T/; sed 's/textured_floor.mtl/plain.mtl/' $D/textured_floor.obj > $T/plain_floor.obj
sed "s#file = \"textured_floor.obj\"#file = \"$T/textured_floor.obj\"#" $D/textured.toml > $T/textured.toml
sed "s#file = \"textured_floor.obj\"#file = \"$T/plain_floor.obj\"#" $D/textured.toml > $T/plain.toml
cp $D/env_map.toml $D/sky.exr $T/ 2>/dev/null; sed -i "s#\"sky.exr\"#\"$T/sky.exr\"#" $T/env_map.toml
awk '/^\[environment\]/{print; print "radiance = [0.5, 0.5, 0.5]"; skip=1; next} skip && /^\[/{skip=0} !skip' $T/env_map.toml > $T/env_const.toml
for rep in 1 2; do for s in plain textured env_const env_map; do
  printf "%s: " $s; $B render $T/$s.toml $R --size 1024x1024 --spp 256 --exr $T/o.exr 2>&1 | grep -E "^rendered" | sed 's/.*: //'
done; done
grep -A2 "^\[environment\]" $T/env_const.toml
