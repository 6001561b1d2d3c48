// Streams frames back to back through the gate-level netlist of the detector, compiled by
// Verilator.
//
// Usage: gatelevel FRAMES STALL SEED {WIDTH HEIGHT THRESHOLD BUDGET ALL_MAXIMA}...
//   FRAMES  the frames' raw 8-bit gray pixels, one after the other, each WIDTH × HEIGHT in
//           raster order
//   STALL   probability of an input bubble, and of the corner output not being ready, on each
//           cycle, scaled by 2**32
//   THRESHOLD, BUDGET, ALL_MAXIMA  the frame's run-time parameters, set on the ports as its
//           first pixel is offered and held until the next frame's is
//
// The netlist is the detector as a board synthesises it, with a synchronous reset: the
// harness holds reset for a few cycles, then offers the pixels with the stream rules kept
// (an offered pixel holds until it is taken) and takes corner records. stdout gets
// "start C" as each frame's first pixel is taken and "C PAYLOAD" for each corner record, its
// payload in hexadecimal, C the cycle of the transfer counted from 0 at the release of reset,
// as Amaranth's simulator counts the cycles of a simulation. The framing bits come from the
// Python layouts as -D definitions (PIXEL_EOL_BIT, PIXEL_EOF_BIT, CORNER_EOF_BIT).

#include "Vnetlist.h"
#include "verilated.h"
#include "stream_drive.h"

#include <cstdint>
#include <cstdio>
#include <memory>
#include <vector>

namespace {

struct Frame {
    uint64_t width, height, threshold, budget, all_maxima;
    std::vector<uint8_t> pixels;
};

}  // namespace

int main(int argc, char** argv) {
    if (argc < 9 || (argc - 4) % 5 != 0) {
        std::fprintf(stderr, "usage: %s FRAMES STALL SEED {WIDTH HEIGHT THRESHOLD BUDGET "
                     "ALL_MAXIMA}...\n", argv[0]);
        return 2;
    }
    drive::Stalls stalls(drive::parse(argv[2], "STALL"), drive::parse(argv[3], "SEED"));
    FILE* in = std::fopen(argv[1], "rb");
    if (in == nullptr) {
        std::fprintf(stderr, "cannot open %s\n", argv[1]);
        return 2;
    }
    std::vector<Frame> frames;
    uint64_t widest = 0;
    for (int i = 4; i < argc; i += 5) {
        Frame f{drive::parse(argv[i], "WIDTH"), drive::parse(argv[i + 1], "HEIGHT"),
                drive::parse(argv[i + 2], "THRESHOLD"), drive::parse(argv[i + 3], "BUDGET"),
                drive::parse(argv[i + 4], "ALL_MAXIMA"), {}};
        f.pixels.resize(f.width * f.height);
        if (f.pixels.empty()
                || std::fread(f.pixels.data(), 1, f.pixels.size(), in) != f.pixels.size()) {
            std::fprintf(stderr, "cannot read frame %zu's %llu pixels from %s\n", frames.size(),
                         static_cast<unsigned long long>(f.pixels.size()), argv[1]);
            return 2;
        }
        widest = f.width > widest ? f.width : widest;
        frames.push_back(std::move(f));
    }
    std::fclose(in);

    auto context = std::make_unique<VerilatedContext>();
    auto top = std::make_unique<Vnetlist>(context.get());
    top->i_valid = 0;
    top->corners_ready = 0;
    drive::reset(*top);

    // The longest silence of a healthy design is its drain after a frame, a few lines.
    const uint64_t idle_limit = 64 * (widest + 64);
    const std::size_t words = sizeof top->corners_payload / sizeof top->corners_payload[0];
    uint64_t cycle = 0, idle = 0, next = 0;
    std::size_t fed = 0, closed = 0;
    bool offered = false;
    while (closed < frames.size()) {
        if (fed < frames.size() && next == frames[fed].pixels.size()) {
            ++fed;
            next = 0;
        }
        if (fed < frames.size()) {
            const Frame& f = frames[fed];
            const bool was_offered = offered;
            drive::offer_pixel(*top, offered, next, f.pixels, f.width, stalls);
            if (offered && !was_offered && next == 0) {
                top->threshold = f.threshold;
                top->budget = f.budget;
                top->all_maxima = f.all_maxima;
            }
        } else {
            top->i_valid = 0;
        }
        top->corners_ready = !stalls();
        top->clk = 0;
        top->eval();
        // Handshakes are sampled before the rising edge that completes them.
        const bool took_pixel = offered && top->i_ready;
        const bool took_corner = top->corners_valid && top->corners_ready;
        bool eof = false;
        if (took_pixel && next == 0)
            std::printf("start %llu\n", static_cast<unsigned long long>(cycle));
        if (took_corner) {
            const auto& p = top->corners_payload;
            std::printf("%llu ", static_cast<unsigned long long>(cycle));
            for (std::size_t i = words; i-- > 0;) std::printf("%08x", static_cast<unsigned>(p[i]));
            std::printf("\n");
            eof = (p[CORNER_EOF_BIT / 32] >> (CORNER_EOF_BIT % 32)) & 1;
        }
        top->clk = 1;
        top->eval();
        ++cycle;
        if (took_pixel) {
            offered = false;
            ++next;
        }
        if (eof)
            ++closed;
        idle = took_pixel || took_corner ? 0 : idle + 1;
        if (idle > idle_limit) {
            std::fprintf(stderr, "no transfer for %llu cycles at cycle %llu: frame %zu, "
                         "%llu pixels in, %zu frames closed\n",
                         static_cast<unsigned long long>(idle_limit),
                         static_cast<unsigned long long>(cycle), fed,
                         static_cast<unsigned long long>(next), closed);
            return 3;
        }
    }
    top->final();
    return 0;
}
