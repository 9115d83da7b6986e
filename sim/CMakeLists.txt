# the MuJoCo playroom: scene, environment API, task oracles.
# Debian's mujoco config names a qhull include folder that the package does not ship; drop it.
get_target_property(_mj_inc mujoco::mujoco INTERFACE_INCLUDE_DIRECTORIES)
list(FILTER _mj_inc EXCLUDE REGEX "qhull")
set_target_properties(mujoco::mujoco PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_mj_inc}")
add_library(mcil_sim STATIC env.cc playroom_xml.cc tasks.cc)
target_link_libraries(mcil_sim PUBLIC mujoco::mujoco PkgConfig::OSMESA mcil_proto mcil_common)
