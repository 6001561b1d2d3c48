// Streams one frame through the Verilator model of the detector, with no host call per cycle.
//
// Usage: harness WIDTH HEIGHT THRESHOLD BUDGET ALL_MAXIMA STALL SEED IDLE_LIMIT < FRAME
//   FRAME       raw 8-bit gray pixels, WIDTH × HEIGHT, raster order, on stdin (read whole
//               before anything is written, so the caller can write it and then read)
//   THRESHOLD, BUDGET, ALL_MAXIMA  the frame's run-time parameters, on the detector's ports
//   STALL       probability of a bubble or a back-pressure cycle, scaled by 2**32
//   IDLE_LIMIT  cycles without any transfer after which the design is declared stuck
//
// stdout is a binary log read by harris_fpga/sim/verilator.py: a header of five little-endian
// uint32 (magic, version, tap words, corner words, record words), then fixed-size records
// {uint64 cycle, uint32 tag, uint32 words[record words]} in the order things happened. Tags:
// START (first input pixel accepted), TAP (one `pixels` transfer), CORNER (one `corners`
// transfer), END (the frame is complete; its cycle is the number of cycles run). Payloads are
// the ports' raw bits, 32 per word.
//
// The stream rules are kept on every port of the detector: an input pixel, once offered, holds
// its payload and valid until it is taken; the two ready inputs are drawn independently on each
// cycle. The stall decisions come from splitmix64 seeded with SEED, drawn in the order of
// harris_fpga/sim/stalls.py (input bubble, tap ready, corner ready), as Amaranth's simulator
// draws them, so both engines stall on the same cycles. The model is the bench of verilator.py, whose inputs are registered: the values set
// before a rising edge are those the detector sees during the cycle that the edge starts.
// The bit positions of the framing flags come from the Python layouts as -D definitions
// (PIXEL_EOL_BIT, PIXEL_EOF_BIT, TAP_EOL_BIT, CORNER_EOF_BIT), so this file never repeats them.

#include "Vdut.h"
#include "verilated.h"
#include "stream_drive.h"

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <vector>

#include <unistd.h>

namespace {

constexpr uint32_t MAGIC = 0x52524148;  // "HARR"
constexpr uint32_t VERSION = 1;
enum Tag : uint32_t { START = 0, TAP = 1, CORNER = 2, END = 3 };

// Verilator holds ports up to 64 bits in an integer and wider ones in a VlWide of 32-bit words.
template <std::size_t N>
std::size_t words_of(const VlWide<N>&) { return N; }
template <typename T>
std::size_t words_of(const T&) { return (sizeof(T) + 3) / 4; }

template <std::size_t N>
void copy_words(const VlWide<N>& value, uint32_t* out) {
    for (std::size_t i = 0; i < N; ++i) out[i] = value[i];
}
template <typename T>
void copy_words(const T& value, uint32_t* out) {
    const uint64_t bits = value;
    out[0] = static_cast<uint32_t>(bits);
    if (sizeof(T) > 4) out[1] = static_cast<uint32_t>(bits >> 32);
}

bool bit(const uint32_t* words, unsigned index) { return (words[index / 32] >> (index % 32)) & 1; }

class Log {
  public:
    // A record is {uint64 cycle, uint32 tag, uint32 words[]}, staged whole and copied into a
    // buffer of our own: stdio's fwrite would lock the stream for every record, a tenth of a
    // cycle's cost.
    explicit Log(std::size_t record_words)
        : record_(3 + record_words, 0), buffer_(1 << 20), used_(0) {}
    void header(uint32_t tap_words, uint32_t corner_words) {
        const uint32_t head[5] = {MAGIC, VERSION, tap_words, corner_words,
                                  static_cast<uint32_t>(record_.size() - 3)};
        put(head, sizeof head);
    }
    uint32_t* words() { return record_.data() + 3; }
    void record(uint64_t cycle, Tag tag) {
        record_[0] = static_cast<uint32_t>(cycle);
        record_[1] = static_cast<uint32_t>(cycle >> 32);
        record_[2] = tag;
        put(record_.data(), record_.size() * sizeof(uint32_t));
        std::fill(record_.begin() + 3, record_.end(), 0);
    }
    // Flushed at each finished row so that the host can show rows as they come out.
    void flush() {
        const char* data = buffer_.data();
        while (used_ > 0) {
            const ssize_t wrote = ::write(STDOUT_FILENO, data, used_);
            if (wrote < 0 && errno == EINTR) continue;
            if (wrote <= 0) fail("cannot write the output log");
            data += wrote;
            used_ -= static_cast<std::size_t>(wrote);
        }
    }

  private:
    static void fail(const char* what) {
        std::fprintf(stderr, "%s: %s\n", what, std::strerror(errno));
        std::exit(1);
    }
    void put(const void* data, std::size_t size) {
        if (used_ + size > buffer_.size()) flush();
        std::memcpy(buffer_.data() + used_, data, size);
        used_ += size;
    }
    std::vector<uint32_t> record_;
    std::vector<char> buffer_;
    std::size_t used_;
};

}  // namespace

int main(int argc, char** argv) {
    if (argc != 9) {
        std::fprintf(stderr,
                     "usage: %s WIDTH HEIGHT THRESHOLD BUDGET ALL_MAXIMA STALL SEED IDLE_LIMIT"
                     " < FRAME\n", argv[0]);
        return 2;
    }
    const uint64_t width = drive::parse(argv[1], "WIDTH");
    const uint64_t height = drive::parse(argv[2], "HEIGHT");
    const uint64_t threshold = drive::parse(argv[3], "THRESHOLD");
    const uint64_t budget = drive::parse(argv[4], "BUDGET");
    const uint64_t all_maxima = drive::parse(argv[5], "ALL_MAXIMA");
    const uint64_t stall = drive::parse(argv[6], "STALL");
    drive::Stalls stalls(stall, drive::parse(argv[7], "SEED"));
    const uint64_t idle_limit = drive::parse(argv[8], "IDLE_LIMIT");
    const uint64_t pixels = width * height;
    if (pixels == 0) {
        std::fprintf(stderr, "the frame must have at least one pixel\n");
        return 2;
    }

    std::vector<uint8_t> frame(pixels);
    if (std::fread(frame.data(), 1, pixels, stdin) != pixels) {
        std::fprintf(stderr, "cannot read %llu pixels from stdin\n",
                     static_cast<unsigned long long>(pixels));
        return 2;
    }
    auto context = std::make_unique<VerilatedContext>();
    auto top = std::make_unique<Vdut>(context.get());
    const std::size_t tap_words = words_of(top->pixels_payload);
    const std::size_t corner_words = words_of(top->corners_payload);
    Log log(tap_words > corner_words ? tap_words : corner_words);
    log.header(tap_words, corner_words);

    // The model has no reset: every register starts from its initial value, as in Amaranth's
    // simulator. A first evaluation with the clock low settles it without a clock edge.
    top->threshold = threshold;
    top->budget = budget;
    top->all_maxima = all_maxima;
    top->i_valid = 0;
    top->pixels_ready = 0;
    top->corners_ready = 0;
    top->clk = 0;
    top->eval();

    uint64_t cycle = 0, idle = 0, taps = 0, next = 0;
    bool offered = false, started = false, closed = false;
    while (taps < pixels || !closed) {
        // A new pixel may be offered only once the previous offer has been taken.
        drive::offer_pixel(*top, offered, next, frame, width, stalls);
        top->pixels_ready = !stalls();
        top->corners_ready = !stalls();
        top->clk = 0;
        top->eval();
        top->clk = 1;
        top->eval();

        bool moved = false;
        if (offered && top->i_ready) {
            if (!started) {
                log.record(cycle, START);
                started = true;
            }
            offered = false;
            ++next;
            moved = true;
        }
        if (top->pixels_valid && top->pixels_ready) {
            copy_words(top->pixels_payload, log.words());
            const bool row_done = bit(log.words(), TAP_EOL_BIT);
            log.record(cycle, TAP);
            if (row_done) log.flush();
            ++taps;
            moved = true;
        }
        if (top->corners_valid && top->corners_ready) {
            copy_words(top->corners_payload, log.words());
            closed = closed || bit(log.words(), CORNER_EOF_BIT);
            log.record(cycle, CORNER);
            moved = true;
        }
        idle = moved ? 0 : idle + 1;
        if (idle > idle_limit) {
            log.flush();
            std::fprintf(stderr,
                         "no transfer for %llu cycles at cycle %llu: %llu of %llu pixels in, "
                         "%llu taps out, frame %s\n",
                         static_cast<unsigned long long>(idle_limit),
                         static_cast<unsigned long long>(cycle),
                         static_cast<unsigned long long>(next),
                         static_cast<unsigned long long>(pixels),
                         static_cast<unsigned long long>(taps), closed ? "closed" : "not closed");
            return 3;
        }
        ++cycle;
    }
    log.record(cycle, END);
    log.flush();
    top->final();
    return 0;
}
