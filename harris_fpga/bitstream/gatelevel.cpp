// Streams one frame through the gate-level netlist of the detector, compiled by Verilator.
//
// Usage: gatelevel FRAME WIDTH HEIGHT THRESHOLD STALL SEED
//   FRAME   raw 8-bit gray pixels, WIDTH × HEIGHT, raster order
//   STALL   probability of an input bubble, and of the corner output not being ready, on each
//           cycle, scaled by 2**32
//
// The netlist is the detector as a board synthesises it, with a synchronous reset: the
// harness holds reset for a few cycles, then offers the pixels with the stream rules kept
// (an offered pixel holds until it is taken) and takes corner records. stdout gets one line
// per corner record, "x y score corner eof", then "cycles N" once the frame's closing record
// is out. The framing bits come from the Python layouts as -D definitions (PIXEL_EOL_BIT,
// PIXEL_EOF_BIT, CORNER_X_BIT, CORNER_Y_BIT, CORNER_SCORE_BIT, CORNER_CORNER_BIT,
// CORNER_EOF_BIT).

#include "Vnetlist.h"
#include "verilated.h"
#include "stream_drive.h"

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <vector>

namespace {

template <typename T>
uint64_t field(const T& words, unsigned offset, unsigned width) {
    uint64_t value = 0;
    for (unsigned i = 0; i < width; ++i) {
        const unsigned bit = offset + i;
        value |= static_cast<uint64_t>((words[bit / 32] >> (bit % 32)) & 1) << i;
    }
    return value;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 7) {
        std::fprintf(stderr, "usage: %s FRAME WIDTH HEIGHT THRESHOLD STALL SEED\n", argv[0]);
        return 2;
    }
    const uint64_t width = drive::parse(argv[2], "WIDTH");
    const uint64_t height = drive::parse(argv[3], "HEIGHT");
    const uint64_t threshold = drive::parse(argv[4], "THRESHOLD");
    const uint64_t stall = drive::parse(argv[5], "STALL");
    drive::Stalls stalls(stall, drive::parse(argv[6], "SEED"));
    const uint64_t pixels = width * height;
    std::vector<uint8_t> frame(pixels);
    FILE* in = std::fopen(argv[1], "rb");
    if (pixels == 0 || in == nullptr || std::fread(frame.data(), 1, pixels, in) != pixels) {
        std::fprintf(stderr, "cannot read %llu pixels from %s\n",
                     static_cast<unsigned long long>(pixels), argv[1]);
        return 2;
    }
    std::fclose(in);

    auto context = std::make_unique<VerilatedContext>();
    auto top = std::make_unique<Vnetlist>(context.get());
    auto tick = [&] {
        top->clk = 0;
        top->eval();
        top->clk = 1;
        top->eval();
    };
    top->threshold = threshold;
    top->i_valid = 0;
    top->corners_ready = 0;
    top->rst = 1;
    for (int i = 0; i < 4; ++i) tick();
    top->rst = 0;

    // The longest silence of a healthy design is its drain after the frame, a few lines.
    const uint64_t idle_limit = 64 * (width + 64);
    uint64_t cycle = 0, idle = 0, next = 0;
    bool offered = false, closed = false;
    while (!closed) {
        drive::offer_pixel(*top, offered, next, frame, width, stalls);
        top->corners_ready = !stalls();
        top->clk = 0;
        top->eval();
        // Handshakes are sampled before the rising edge that completes them.
        const bool took_pixel = offered && top->i_ready;
        const bool took_corner = top->corners_valid && top->corners_ready;
        uint64_t x = 0, y = 0, score = 0, corner = 0, eof = 0;
        if (took_corner) {
            const auto& p = top->corners_payload;
            x = field(p, CORNER_X_BIT, 16);
            y = field(p, CORNER_Y_BIT, 16);
            score = field(p, CORNER_SCORE_BIT, 32);
            corner = field(p, CORNER_CORNER_BIT, 1);
            eof = field(p, CORNER_EOF_BIT, 1);
        }
        top->clk = 1;
        top->eval();
        if (took_pixel) {
            offered = false;
            ++next;
        }
        if (took_corner) {
            std::printf("%llu %llu %lld %llu %llu\n", static_cast<unsigned long long>(x),
                        static_cast<unsigned long long>(y),
                        static_cast<long long>(static_cast<int32_t>(static_cast<uint32_t>(score))),
                        static_cast<unsigned long long>(corner),
                        static_cast<unsigned long long>(eof));
            closed = eof != 0;
        }
        idle = took_pixel || took_corner ? 0 : idle + 1;
        if (idle > idle_limit) {
            std::fprintf(stderr, "no transfer for %llu cycles at cycle %llu: %llu of %llu "
                         "pixels in\n", static_cast<unsigned long long>(idle_limit),
                         static_cast<unsigned long long>(cycle),
                         static_cast<unsigned long long>(next),
                         static_cast<unsigned long long>(pixels));
            return 3;
        }
        ++cycle;
    }
    std::printf("cycles %llu\n", static_cast<unsigned long long>(cycle));
    top->final();
    return 0;
}
