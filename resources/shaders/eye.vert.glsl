// Head Shop eye shader, vertex stage: passes each vertex's rest direction from its eyeball centre.

//@replace //VTK::Normal::Dec
in vec3 eyeDir;           // unit vector from the eyeball centre in the rest pose; +z is the gaze
out vec3 eyeDirVS;

//@replace //VTK::Normal::Impl
eyeDirVS = eyeDir;
