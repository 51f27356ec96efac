// Run one torchsoft robot in the Voxelyze library (jonhiller/Voxelyze, "VX2") and print
// its fitness as one JSON line. torchsoft's own code: it only calls the library's public
// API. Build with scripts/voxelyze/build_vx2_driver.sh VOXELYZE_CHECKOUT.
//
// Input (a text file, or stdin with "-"), whitespace separated:
//   torchsoft-vx2 1
//   voxel_size E_soft E_hard density poisson mu_s mu_k zeta_internal zeta_global zeta_floor
//   gz floor self_collision dt_fraction settle_time cycles amplitude frequency
//   N                          number of voxels
//   i j k material phase fixed  (N lines; material 1 passive, 2 muscle, 3 hard)
// With --positions the JSON also lists every voxel's final centre (metres), in input order;
// with --trace K, "trace" holds [time, centres] before every K-th step.
// Grid indices are used as given; the caller lowers the body so its lowest layer is k = 0.
// Voxelyze puts voxel centres at (i, j, k) * L and its floor acts on the centre at z = 0,
// so displacements are the same as torchsoft's.
#include "Voxelyze.h"
#include <chrono>
#include <cstdlib>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

struct Cell { int i, j, k, mat; double phase; int fixed; };

static Vec3D<double> centreOfMass(CVoxelyze& vx) {
	Vec3D<double> sum(0, 0, 0);
	double mass = 0;
	for (int n = 0; n < vx.voxelCount(); n++) {
		CVX_Voxel* v = vx.voxel(n);
		double m = v->material()->mass();
		sum += v->position() * m;
		mass += m;
	}
	return sum / mass;
}

int main(int argc, char** argv) {
	bool printPositions = false;
	long traceEvery = 0;
	for (int a = 2; a < argc; a++) {
		std::string arg = argv[a];
		if (arg == "--positions") printPositions = true;
		else if (arg == "--trace" && a + 1 < argc) traceEvery = std::atol(argv[++a]);
		else { std::cerr << "usage: vx2_driver ROBOT.txt|- [--positions] [--trace K]\n"; return 2; }
	}
	if (argc < 2 || traceEvery < 0) { std::cerr << "usage: vx2_driver ROBOT.txt|- [--positions] [--trace K]\n"; return 2; }
	std::ifstream file;
	std::istream* in = &std::cin;
	if (std::string(argv[1]) != "-") { file.open(argv[1]); in = &file; }
	std::string magic; int version = 0;
	*in >> magic >> version;
	if (magic != "torchsoft-vx2" || version != 1) { std::cerr << "not a torchsoft-vx2 v1 file\n"; return 2; }
	double L, E, Ehard, rho, nu, mus, muk, zi, zg, zf, gz, dtFrac, settle, cycles, amp, freq;
	int floorOn, selfCol, n;
	*in >> L >> E >> Ehard >> rho >> nu >> mus >> muk >> zi >> zg >> zf;
	*in >> gz >> floorOn >> selfCol >> dtFrac >> settle >> cycles >> amp >> freq >> n;
	std::vector<Cell> cells(n);
	for (auto& c : cells) *in >> c.i >> c.j >> c.k >> c.mat >> c.phase >> c.fixed;
	if (!*in) { std::cerr << "truncated robot file\n"; return 2; }

	CVoxelyze vx(L);
	CVX_Material* mats[4] = {nullptr, nullptr, nullptr, nullptr};
	for (int m = 1; m <= 3; m++) {
		mats[m] = vx.addMaterial((float)(m == 3 ? Ehard : E), (float)rho);
		mats[m]->setPoissonsRatio((float)nu);
		mats[m]->setStaticFriction((float)mus);
		mats[m]->setKineticFriction((float)muk);
		mats[m]->setInternalDamping((float)zi);
		mats[m]->setGlobalDamping((float)zg);
		mats[m]->setCollisionDamping((float)zf);
		mats[m]->setCte(m == 2 ? 1.0f : 0.0f);  // temperature = amplitude * sin(...)
	}
	std::vector<CVX_Voxel*> voxels;
	for (auto& c : cells) {
		CVX_Voxel* v = vx.setVoxel(mats[c.mat], c.i, c.j, c.k);
		if (c.fixed) v->external()->setFixedAll();
		voxels.push_back(v);
	}
	vx.setGravity((float)(-gz / 9.80665));
	vx.enableFloor(floorOn != 0);
	vx.enableCollisions(selfCol != 0);

	auto start = std::chrono::steady_clock::now();
	const double pi = 3.14159265358979323846;
	double dt = dtFrac * vx.recommendedTimeStep();
	double duration = settle + cycles / freq;
	long steps = (long)std::ceil(duration / dt - 1e-9);
	long settleSteps = (long)std::ceil(settle / dt - 1e-9);
	Vec3D<double> comSettle = centreOfMass(vx);
	bool diverged = false;
	std::string trace;  // every K steps: [time, [[x, y, z] per voxel]]
	auto frame = [&](long s) {
		char buf[64];
		std::snprintf(buf, sizeof buf, "%s[%.9g, [", trace.empty() ? "" : ", ", s * dt);
		trace += buf;
		for (size_t q = 0; q < voxels.size(); q++) {
			Vec3D<double> p = voxels[q]->position();
			std::snprintf(buf, sizeof buf, "%s[%.9g, %.9g, %.9g]", q ? ", " : "", p.x, p.y, p.z);
			trace += buf;
		}
		trace += "]]";
	};
	for (long s = 0; s < steps; s++) {
		if (traceEvery && s % traceEvery == 0) frame(s);
		if (s == settleSteps) comSettle = centreOfMass(vx);
		double t = s * dt;
		if (t >= settle - 1e-12) {
			for (size_t q = 0; q < voxels.size(); q++)
				if (cells[q].mat == 2) voxels[q]->setTemperature((float)(amp * std::sin(2 * pi * (freq * t + cells[q].phase))));
		}
		if (!vx.doTimeStep((float)dt)) { diverged = true; break; }
	}
	if (settleSteps >= steps) comSettle = centreOfMass(vx);
	Vec3D<double> d = (centreOfMass(vx) - comSettle) / L;
	double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
	double fit = std::sqrt(d.x * d.x + d.y * d.y);
	if (diverged || !std::isfinite(fit)) std::printf("{\"fitness\": null, ");
	else std::printf("{\"fitness\": %.9g, ", fit);
	std::printf("\"displacement\": [%.9g, %.9g, %.9g], \"dt\": %.9g, \"steps\": %ld, "
	            "\"diverged\": %s, \"wall_s\": %.6f",
	            d.x, d.y, d.z, dt, steps, diverged ? "true" : "false", wall);
	if (printPositions) {  // final voxel centres in metres, in input order
		std::printf(", \"positions\": [");
		for (size_t q = 0; q < voxels.size(); q++) {
			Vec3D<double> p = voxels[q]->position();
			std::printf("%s[%.9g, %.9g, %.9g]", q ? ", " : "", p.x, p.y, p.z);
		}
		std::printf("]");
	}
	if (traceEvery) std::printf(", \"trace\": [%s]", trace.c_str());
	std::printf("}\n");
	return 0;
}
