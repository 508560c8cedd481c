<!--
  atrium: a user world for `gisthoming simulate --world atrium.xml --route atrium.csv`.

  Three rooms joined by 1.2 m doorways, then a tall atrium. The route (atrium.csv, 13.1 m,
  both corners of radius 1 m) starts in the office (x -1.5..2, y -1.5..1.5) heading +x,
  goes through a doorway at x = 2 into the gallery (x 2..8, y -1.5..2), turns left through a
  doorway at y = 2 into the lounge (x 4..8, y 2..6), turns right through a doorway at x = 8 and
  ends 2 m inside the atrium (x 8..22, y -5..11, 6 m tall), 12 m from its far wall.

  Environment only: gisthoming adds the robot and its camera. Walls and floors use MuJoCo's
  built-in textures; the posters are the PNG files next to this file (make_atrium.py).
  Lengths in metres, z up, the floor is z = 0. Every obstacle is at least 0.6 m from the route.
-->
<mujoco model="atrium">
  <compiler angle="degree"/>
  <statistic center="8 3 1" extent="12"/>
  <visual>
    <quality offsamples="0"/>
    <headlight ambient=".35 .35 .35" diffuse=".35 .35 .35" specular=".05 .05 .05"/>
    <map znear="0.004" zfar="5"/>
  </visual>
  <asset>
    <!-- floors -->
    <texture name="carpet" type="2d" builtin="checker" rgb1=".30 .34 .44" rgb2=".26 .29 .38"
             width="128" height="128" mark="random" random="0.06" markrgb=".55 .6 .7"/>
    <material name="carpet" texture="carpet" texrepeat="2 2" texuniform="true"/>
    <texture name="boards" type="2d" builtin="gradient" rgb1=".62 .42 .24" rgb2=".42 .26 .14"
             width="64" height="256" mark="edge" markrgb=".25 .15 .08"/>
    <material name="boards" texture="boards" texrepeat="4 1" texuniform="true" specular=".3"/>
    <texture name="rug" type="2d" builtin="checker" rgb1=".62 .70 .52" rgb2=".86 .86 .78"
             width="64" height="64"/>
    <material name="rug" texture="rug" texrepeat="1.5 1.5" texuniform="true"/>
    <texture name="stone" type="2d" builtin="checker" rgb1=".70 .68 .64" rgb2=".55 .54 .52"
             width="256" height="256" mark="edge" markrgb=".35 .34 .33"/>
    <material name="stone" texture="stone" texrepeat=".5 .5" texuniform="true" specular=".2"/>
    <!-- walls -->
    <texture name="office_wall" type="2d" builtin="flat" rgb1=".78 .82 .88" width="256"
             height="256" mark="random" random="0.03" markrgb=".35 .38 .48"/>
    <material name="office_wall" texture="office_wall" texrepeat="3 1"/>
    <texture name="gallery_wall" type="2d" builtin="checker" rgb1=".80 .62 .42"
             rgb2=".68 .50 .34" width="64" height="64"/>
    <material name="gallery_wall" texture="gallery_wall" texrepeat="6 2"/>
    <texture name="lounge_wall" type="2d" builtin="gradient" rgb1=".60 .78 .58"
             rgb2=".26 .46 .32" width="128" height="128" mark="cross" markrgb=".9 .95 .85"/>
    <material name="lounge_wall" texture="lounge_wall" texrepeat="4 1"/>
    <texture name="atrium_wall" type="2d" builtin="flat" rgb1=".84 .82 .78" width="256"
             height="256" mark="edge" markrgb=".45 .43 .40"/>
    <material name="atrium_wall" texture="atrium_wall" texrepeat="7 3"/>
    <texture name="glass" type="2d" builtin="gradient" rgb1=".75 .85 .95" rgb2=".25 .45 .70"
             width="64" height="64" mark="edge" markrgb=".15 .15 .18"/>
    <material name="glass" texture="glass" specular=".6" emission=".2"/>
    <!-- posters (PNG files next to this file) -->
    <texture name="office" type="2d" file="atrium_office.png"/>
    <material name="office" texture="office"/>
    <texture name="gallery" type="2d" file="atrium_gallery.png"/>
    <material name="gallery" texture="gallery"/>
    <texture name="lounge" type="2d" file="atrium_lounge.png"/>
    <material name="lounge" texture="lounge"/>
    <texture name="atrium" type="2d" file="atrium_atrium.png"/>
    <material name="atrium" texture="atrium"/>
    <texture name="exhibit" type="2d" file="atrium_exhibit.png"/>
    <material name="exhibit" texture="exhibit"/>
    <!-- plain materials -->
    <material name="lintel" rgba=".92 .92 .90 1"/>
    <material name="ceiling" rgba=".90 .90 .88 1"/>
    <material name="skylight" rgba=".95 .97 1 1" emission=".5"/>
    <material name="wood" rgba=".55 .36 .20 1" specular=".3"/>
    <material name="metal" rgba=".25 .27 .30 1" specular=".5"/>
    <material name="fabric" rgba=".70 .20 .18 1"/>
    <material name="column" rgba=".86 .84 .80 1" specular=".2"/>
    <material name="leaves" rgba=".20 .45 .18 1"/>
    <material name="pot" rgba=".62 .34 .22 1"/>
  </asset>
  <worldbody>
    <light name="key" type="directional" pos="8 3 8" dir=".3 .4 -1" diffuse=".45 .45 .42"
           castshadow="false"/>
    <light name="fill" type="directional" pos="8 3 8" dir="-.4 -.2 -1" diffuse=".2 .2 .22"
           castshadow="false"/>

    <!-- office: x -1.5..2, y -1.5..1.5, 2.6 m tall -->
    <geom name="office_south" type="box" pos=".2 -1.55 1.3" size="1.8 .05 1.3" material="office_wall"/>
    <geom name="office_north" type="box" pos=".2 1.55 1.3" size="1.8 .05 1.3" material="office_wall"/>
    <geom name="office_west" type="box" pos="-1.55 0 1.3" size=".05 1.6 1.3" material="office_wall"/>
    <geom name="door1_north" type="box" pos="2 1.325 1.3" size=".05 .725 1.3" material="office_wall"/>
    <geom name="door1_south" type="box" pos="2 -1.1 1.3" size=".05 .5 1.3" material="office_wall"/>
    <geom name="door1_lintel" type="box" pos="2 0 2.35" size=".05 .6 .25" material="lintel"/>
    <geom name="desk" type="box" pos=".3 1.1 .72" size=".6 .3 .03" material="wood"/>
    <geom name="desk_side_w" type="box" pos="-.25 1.1 .35" size=".03 .28 .35" material="wood"/>
    <geom name="desk_side_e" type="box" pos=".85 1.1 .35" size=".03 .28 .35" material="wood"/>
    <geom name="shelf" type="box" pos="-1.3 -.9 .9" size=".2 .5 .9" material="wood"/>
    <geom name="office_poster_n" type="box" pos="1.94 1.1 1.4" size=".01 .36 .27" euler="0 0 180" material="office"/>
    <geom name="office_poster_s" type="box" pos="1.94 -1.1 1.2" size=".01 .36 .27" euler="0 0 180" material="exhibit"/>
    <geom name="office_floor" type="plane" pos=".2 0 0" size="1.8 1.6 .5" material="carpet"/>
    <geom name="office_ceiling" type="plane" pos=".2 0 2.6" size="1.8 1.6 .5" zaxis="0 0 -1" material="ceiling"/>

    <!-- gallery: x 2..8, y -1.5..2 -->
    <geom name="gallery_south" type="box" pos="5 -1.55 1.3" size="3 .05 1.3" material="gallery_wall"/>
    <geom name="door2_west" type="box" pos="3.475 2 1.3" size="1.425 .05 1.3" material="gallery_wall"/>
    <geom name="door2_east" type="box" pos="7.025 2 1.3" size=".925 .05 1.3" material="gallery_wall"/>
    <geom name="door2_lintel" type="box" pos="5.5 2 2.35" size=".6 .05 .25" material="lintel"/>
    <geom name="gallery_poster_e" type="box" pos="7.94 0 1.3" size=".01 .48 .36" euler="0 0 180" material="gallery"/>
    <geom name="gallery_poster_n" type="box" pos="3.2 1.94 1.3" size=".01 .36 .27" euler="0 0 -90" material="exhibit"/>
    <geom name="gallery_poster_s" type="box" pos="5.5 -1.49 1.3" size=".01 .48 .36" euler="0 0 90" material="lounge"/>
    <geom name="bench_seat" type="box" pos="3.6 -1.15 .42" size=".7 .2 .03" material="wood"/>
    <geom name="bench_leg_w" type="box" pos="3.0 -1.15 .2" size=".03 .18 .2" material="metal"/>
    <geom name="bench_leg_e" type="box" pos="4.2 -1.15 .2" size=".03 .18 .2" material="metal"/>
    <geom name="gallery_pot" type="cylinder" pos="7.4 -1.0 .25" size=".22 .25" material="pot"/>
    <geom name="gallery_plant" type="ellipsoid" pos="7.4 -1.0 .85" size=".35 .35 .45" material="leaves"/>
    <geom name="gallery_floor" type="plane" pos="5 .2 0" size="3 1.8 .5" material="boards"/>
    <geom name="gallery_ceiling" type="plane" pos="5 .2 2.6" size="3 1.8 .5" zaxis="0 0 -1" material="ceiling"/>

    <!-- lounge: x 4..8, y 2..6 -->
    <geom name="lounge_west" type="box" pos="4 4 1.3" size=".05 2.05 1.3" material="lounge_wall"/>
    <geom name="lounge_north" type="box" pos="6 6 1.3" size="2.05 .05 1.3" material="lounge_wall"/>
    <geom name="lounge_poster_n" type="box" pos="5.5 5.94 1.35" size=".01 .48 .36" euler="0 0 -90" material="lounge"/>
    <geom name="lounge_poster_e1" type="box" pos="7.94 2.7 1.3" size=".01 .36 .27" euler="0 0 180" material="office"/>
    <geom name="lounge_poster_e2" type="box" pos="7.94 5.3 1.3" size=".01 .36 .27" euler="0 0 180" material="gallery"/>
    <geom name="sofa_seat" type="box" pos="4.55 4.6 .22" size=".4 .8 .22" material="fabric"/>
    <geom name="sofa_back" type="box" pos="4.2 4.6 .55" size=".1 .8 .3" material="fabric"/>
    <geom name="lamp_pole" type="cylinder" pos="7.5 5.5 .8" size=".03 .8" material="metal"/>
    <geom name="lamp_shade" type="cylinder" pos="7.5 5.5 1.65" size=".2 .12" material="lintel"/>
    <geom name="lounge_floor" type="plane" pos="6 4 0" size="2 2 .5" material="rug"/>
    <geom name="lounge_ceiling" type="plane" pos="6 4 2.6" size="2 2 .5" zaxis="0 0 -1" material="ceiling"/>

    <!-- the atrium's west wall (the gallery's and the lounge's east wall), door at y 3.4..4.6 -->
    <geom name="door3_south" type="box" pos="8 -.825 3" size=".05 4.225 3" material="atrium_wall"/>
    <geom name="door3_north" type="box" pos="8 7.825 3" size=".05 3.225 3" material="atrium_wall"/>
    <geom name="door3_lintel" type="box" pos="8 4 4.05" size=".05 .6 1.95" material="atrium_wall"/>

    <!-- atrium: x 8..22, y -5..11, 6 m tall -->
    <geom name="atrium_south" type="box" pos="15 -5 3" size="7.05 .05 3" material="atrium_wall"/>
    <geom name="atrium_north" type="box" pos="15 11 3" size="7.05 .05 3" material="atrium_wall"/>
    <geom name="atrium_east" type="box" pos="22 3 3" size=".05 8.05 3" material="atrium_wall"/>
    <geom name="banner" type="box" pos="21.94 4 2.4" size=".01 1.6 1.2" euler="0 0 180" material="atrium"/>
    <geom name="window_s1" type="box" pos="12 -4.94 2.5" size="1 .01 1.5" material="glass"/>
    <geom name="window_s2" type="box" pos="18 -4.94 2.5" size="1 .01 1.5" material="glass"/>
    <geom name="window_n1" type="box" pos="12 10.94 2.5" size="1 .01 1.5" material="glass"/>
    <geom name="window_n2" type="box" pos="18 10.94 2.5" size="1 .01 1.5" material="glass"/>
    <geom name="column_1" type="cylinder" pos="12 -1 3" size=".3 3" material="column"/>
    <geom name="column_2" type="cylinder" pos="16 -1 3" size=".3 3" material="column"/>
    <geom name="column_3" type="cylinder" pos="20 -1 3" size=".3 3" material="column"/>
    <geom name="column_4" type="cylinder" pos="12 9 3" size=".3 3" material="column"/>
    <geom name="column_5" type="cylinder" pos="16 9 3" size=".3 3" material="column"/>
    <geom name="column_6" type="cylinder" pos="20 9 3" size=".3 3" material="column"/>
    <geom name="planter" type="cylinder" pos="18 7.2 .3" size="1.2 .3" material="pot"/>
    <geom name="planter_tree" type="ellipsoid" pos="18 7.2 1.6" size=".9 .9 1.1" material="leaves"/>
    <geom name="atrium_bench_1" type="box" pos="14 1.2 .22" size=".9 .25 .22" material="wood"/>
    <geom name="atrium_bench_2" type="box" pos="14 6.8 .22" size=".9 .25 .22" material="wood"/>
    <geom name="atrium_exhibit" type="box" pos="8.06 -2.5 1.5" size=".01 .48 .36" material="exhibit"/>
    <geom name="atrium_floor" type="plane" pos="15 3 0" size="7 8 1" material="stone"/>
    <geom name="atrium_roof" type="plane" pos="15 3 6" size="7 8 1" zaxis="0 0 -1" material="skylight"/>
  </worldbody>
</mujoco>
