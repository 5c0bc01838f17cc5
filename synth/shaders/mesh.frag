#version 330 core
// Diffuse shading for the look pass: pyrender's metallic-roughness shader with roughness 0.8 and no metal
// reduces to a Lambert term and a highlight too weak to see, and its two per-pixel sRGB conversions (pow) were
// most of a view's rendering time on a software rasteriser. Gamma 2 stands in for sRGB: a texel t is linear
// albedo t² (the colour factor is linear already, as in glTF), and the square root of the lit value goes back,
// so the output is t × sqrt(factor × light).

struct Material {
    vec3 emissive_factor;
    vec4 base_color_factor;
    float metallic_factor;
    float roughness_factor;
#ifdef HAS_BASE_COLOR_TEX
    sampler2D base_color_texture;
#endif
};

struct DirectionalLight {
    vec3 color;
    float intensity;
    vec3 direction;
};

uniform Material material;
uniform DirectionalLight directional_lights[MAX_DIRECTIONAL_LIGHTS];
uniform int n_directional_lights;
uniform vec3 ambient_light;

in vec3 frag_position;
in vec3 frag_normal;
#ifdef TEXCOORD_0_LOC
in vec2 uv_0;
#endif

out vec4 frag_color;

const float DIFFUSE = 0.96 / 3.141592653589793;  // (1 - dielectric f0) / pi, as pyrender's BRDF

void main()
{
    vec4 texel = vec4(1.0);
#ifdef HAS_BASE_COLOR_TEX
    texel = texture(material.base_color_texture, uv_0);
#endif
    vec3 n = normalize(frag_normal);
    vec3 light = ambient_light;
    for (int i = 0; i < n_directional_lights; i++) {
        float nl = max(dot(n, -directional_lights[i].direction), 0.0);
        light += DIFFUSE * nl * directional_lights[i].intensity * directional_lights[i].color;
    }
    vec4 factor = material.base_color_factor;
    frag_color = vec4(clamp(texel.rgb * sqrt(factor.rgb * light), 0.0, 1.0), texel.a * factor.a);
}
