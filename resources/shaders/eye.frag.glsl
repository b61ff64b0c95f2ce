// Head Shop eye shader, fragment stage: sclera, iris with radial fibres and a dark limbus, and pupil, as
// angles from the gaze axis; VTK's own lighting shades the result. Uniforms (irisColour, scleraColour,
// irisAngle, pupilAngle) are declared by VTK from the custom uniforms: never declare them here.

//@replace //VTK::Normal::Dec
in vec3 eyeDirVS;

//@replace //VTK::Color::Impl
{
  vec3 eyeN = normalize(eyeDirVS);
  float eyeAngle = degrees(acos(clamp(eyeN.z, -1.0, 1.0)));
  float iris = 1.0 - smoothstep(irisAngle - 0.8, irisAngle + 0.4, eyeAngle);
  float pupil = 1.0 - smoothstep(pupilAngle - 0.5, pupilAngle + 0.5, eyeAngle);
  float limbus = smoothstep(irisAngle - 5.0, irisAngle, eyeAngle);
  float fibres = 0.82 + 0.18 * sin(atan(eyeN.y, eyeN.x) * 37.0 + 4.0 * eyeAngle / irisAngle);
  vec3 eyeColour = mix(scleraColour, irisColour * fibres * (1.0 - 0.5 * limbus), iris);
  eyeColour = mix(eyeColour, vec3(0.02, 0.02, 0.025), pupil);
  ambientColor = ambientIntensity * eyeColour;
  diffuseColor = diffuseIntensity * eyeColour;
}
